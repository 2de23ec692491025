"""The API's error contract in the OpenAPI document: one Problem schema for every error.

Routes declare the errors they can answer with :func:`errors` (``responses=errors(401,
404)``); :func:`install_openapi` makes the document say what the server sends: every 4xx
and 5xx response of every operation is ``application/problem+json`` with the
:class:`ProblemOut` schema (FastAPI's own ``HTTPValidationError`` 422 is replaced, since
:mod:`server.problems` answers validation errors as problem documents too). New routes
reuse these declarations, so the document stays the contract that
``tests/server/test_fuzz.py`` checks responses against.
"""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from pydantic import BaseModel, ConfigDict, Field

from server.problems import PROBLEM_JSON


class ProblemItem(BaseModel):
    """One offending input of a problem."""

    field: str | None = Field(default=None, description="the input, e.g. body.scans.0.rssi")
    message: str
    code: str | None = None


class ProblemOut(BaseModel):
    """An RFC 9457 problem document: every error the API answers is one."""

    model_config = ConfigDict(
        title="Problem",
        extra="allow",
        json_schema_extra={
            "examples": [
                {
                    "type": "urn:oil:problem:validation",
                    "title": "Invalid input",
                    "status": 422,
                    "detail": "body.scans.0.readings.1.rssi: Input should be less than or "
                    "equal to 0",
                    "instance": "/v1/binds",
                    "field": "body.scans.0.readings.1.rssi",
                    "errors": [
                        {
                            "field": "body.scans.0.readings.1.rssi",
                            "message": "Input should be less than or equal to 0",
                            "code": "less_than_equal",
                        }
                    ],
                }
            ]
        },
    )

    type: str = Field(description="urn:oil:problem:<code>")
    title: str
    status: int = Field(ge=400, le=599)
    detail: str
    instance: str | None = Field(default=None, description="the request path")
    field: str | None = Field(
        default=None,
        description="the offending input: body.<path>, path.<name>, query.<name>, "
        "header.<name>, or body / path / query as a whole",
    )
    errors: list[ProblemItem] | None = None


#: What each status means in this API (the description of a declared error response).
ERROR_DESCRIPTIONS = {
    400: "the request cannot be read",
    401: "no, unknown or revoked bearer token (`WWW-Authenticate: Bearer`); an expired "
    "one: `urn:oil:problem:token-expired`",
    403: "the token's role may not do this (an admin token is needed)",
    404: "a building, floor, space or bind named by the request does not exist",
    409: "the request contradicts the stored state",
    413: "the request body is over the server's limit (`OIL_MAX_BODY_BYTES`)",
    415: "the request body's media type is not accepted",
    422: "invalid input: `field` names it (body, path or query)",
    503: "the database is busy or unreachable; retry after `Retry-After` seconds",
}

#: Every operation that reads or writes the database may answer these.
COMMON = (422, 503)
#: Operations that need a bearer token.
AUTH = (401,)
ADMIN = (401, 403)


#: Headers that come with some errors.
ERROR_HEADERS: dict[int, dict[str, Any]] = {
    401: {
        "WWW-Authenticate": {
            "description": "the auth scheme: `Bearer`",
            "schema": {"type": "string"},
        }
    },
    503: {
        "Retry-After": {
            "description": "seconds to wait before retrying",
            "schema": {"type": "string"},
        }
    },
}


def errors(*statuses: int, **descriptions: str) -> dict[int | str, dict[str, Any]]:
    """``responses=`` for a route: each status described (``s409="..."`` overrides the
    default text of status 409); :func:`install_openapi` adds the Problem schema."""
    out: dict[int | str, dict[str, Any]] = {}
    for status in sorted(set(statuses) | set(COMMON)):
        text = descriptions.get(f"s{status}", ERROR_DESCRIPTIONS.get(status, "error"))
        out[status] = {"description": text}
        if status in ERROR_HEADERS:
            out[status]["headers"] = ERROR_HEADERS[status]
    return out


#: Headers of a versioned, cacheable document.
ETAG_HEADERS = {
    "ETag": {"description": "the document's version tag", "schema": {"type": "string"}},
    "Cache-Control": {"description": "revalidate with If-None-Match", "schema": {"type": "string"}},
}


def not_modified() -> dict[int | str, dict[str, Any]]:
    """``responses=`` of a versioned document: its 200 carries the ETag; 304 when the
    request's ``If-None-Match`` names it."""
    return {
        200: {"headers": ETAG_HEADERS},
        304: {
            "description": "not modified (If-None-Match matched the ETag)",
            "headers": ETAG_HEADERS,
        },
    }


def created(what: str) -> dict[int | str, dict[str, Any]]:
    """``responses=`` of an idempotent create: its 201 names the new resource's URL and
    says whether an identical earlier request was answered again."""
    return {
        201: {
            "headers": {
                "Idempotent-Replayed": {
                    "description": "`true` when an identical earlier request is answered again",
                    "schema": {"type": "string", "enum": ["true", "false"]},
                },
                "Location": {"description": f"the {what}'s URL", "schema": {"type": "string"}},
            }
        }
    }


def _problem_content(components: dict[str, Any]) -> dict[str, Any]:
    schemas = components.setdefault("schemas", {})
    for name, schema in (
        ProblemOut.model_json_schema(ref_template="#/components/schemas/{model}")
        .pop("$defs", {})
        .items()
    ):
        schemas[name] = schema
    schema = ProblemOut.model_json_schema(ref_template="#/components/schemas/{model}")
    schema.pop("$defs", None)
    schemas["Problem"] = schema
    return {PROBLEM_JSON: {"schema": {"$ref": "#/components/schemas/Problem"}}}


def contract(app: FastAPI) -> dict[str, Any]:
    """The app's OpenAPI document with every error response a Problem document."""
    doc = get_openapi(
        title=app.title,
        version=app.version,
        summary=app.summary,
        description=app.description,
        routes=app.routes,
        tags=app.openapi_tags,
    )
    components = doc.setdefault("components", {})
    content = _problem_content(components)
    for item in doc.get("paths", {}).values():
        for operation in item.values():
            for status, response in operation.get("responses", {}).items():
                if str(status)[0] in "45":
                    response["content"] = content
                    response.setdefault("description", ERROR_DESCRIPTIONS.get(int(status), ""))
    schemas = components.get("schemas", {})
    for name in ("HTTPValidationError", "ValidationError"):
        schemas.pop(name, None)
    return doc


def install_openapi(app: FastAPI) -> None:
    """Serve :func:`contract` (built once) as the app's ``/openapi.json``."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = contract(app)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
