"""The error responses a route declares in OpenAPI: problem documents (RFC 9457)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field

from server.problems import PROBLEM_JSON


class ProblemDoc(BaseModel):
    """An error: ``application/problem+json`` (:mod:`server.problems`)."""

    type: str = Field(examples=["urn:oil:problem:validation"])
    title: str
    status: int
    detail: str
    instance: str | None = None
    field: str | None = Field(default=None, description="the offending input, e.g. query.cursor")
    errors: list[dict[str, Any]] | None = None


_WHY = {
    401: "no bearer token, or an unknown or revoked one",
    403: "the token may not do this (e.g. a user token on an admin route)",
    404: "no such thing (or not the caller's to see)",
    409: "the request contradicts the stored state",
    415: "unsupported media type",
    422: "invalid input; `field` names it",
}
_SCHEMA = ProblemDoc.model_json_schema()


def problems(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """``responses=`` entries for these statuses, each a problem document."""
    return {
        s: {"description": _WHY.get(s, "error"), "content": {PROBLEM_JSON: {"schema": _SCHEMA}}}
        for s in statuses
    }
