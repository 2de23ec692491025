"""Errors as RFC 9457 ``application/problem+json``.

Every error response of the API is a problem document::

    {"type": "urn:oil:problem:validation", "title": "Invalid input", "status": 422,
     "detail": "body.scans.0.readings.1.rssi: Input should be less than or equal to 0",
     "instance": "/v1/scans", "field": "body.scans.0.readings.1.rssi",
     "errors": [{"field": "body.scans.0.readings.1.rssi", "message": "...", "code": "..."}]}

Services raise the domain errors of :mod:`server.errors` (plain exceptions); the
HTTP layer raises :class:`Problem` for what only it knows (401, 403, 415). The handlers
here turn both, FastAPI's request-validation errors and Starlette's HTTP errors into
problem documents. Unexpected exceptions become a 500
problem (and are a bug: the fuzz test looks for them).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DataError, OperationalError
from starlette.exceptions import HTTPException as StarletteHTTPException

from server.errors import Conflict, DomainError, Forbidden, InvalidInput, NotFound

PROBLEM_JSON = "application/problem+json"
log = logging.getLogger("oil.server")

_TITLES = {
    400: "Bad request",
    401: "Authentication required",
    403: "Forbidden",
    404: "Not found",
    405: "Method not allowed",
    409: "Conflict",
    413: "Request body too large",
    415: "Unsupported media type",
    422: "Invalid input",
    500: "Internal server error",
}


class Problem(StarletteHTTPException):
    """An error with a problem document; ``field`` names the offending input."""

    def __init__(
        self,
        status: int,
        detail: str,
        *,
        code: str | None = None,
        field: str | None = None,
        title: str | None = None,
        errors: Sequence[dict[str, Any]] | None = None,
        headers: dict[str, str] | None = None,
        extra: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(status_code=status, detail=detail, headers=headers)
        self.code = code or _default_code(status)
        self.field = field
        self.title = title or _TITLES.get(status, "Error")
        self.errors = (
            list(errors)
            if errors is not None
            else ([{"field": field, "message": detail, "code": self.code}] if field else [])
        )
        self.extra = extra or {}


def _default_code(status: int) -> str:
    return {
        400: "bad-request",
        401: "unauthenticated",
        403: "forbidden",
        404: "not-found",
        405: "method-not-allowed",
        409: "conflict",
        413: "body-too-large",
        415: "unsupported-media-type",
        422: "validation",
    }.get(status, "error" if status < 500 else "server-error")


def problem_response(
    status: int,
    *,
    detail: str,
    instance: str | None = None,
    code: str | None = None,
    title: str | None = None,
    field: str | None = None,
    errors: Sequence[dict[str, Any]] | None = None,
    headers: dict[str, str] | None = None,
    extra: dict[str, Any] | None = None,
) -> JSONResponse:
    body: dict[str, Any] = {
        "type": f"urn:oil:problem:{code or _default_code(status)}",
        "title": title or _TITLES.get(status, "Error"),
        "status": status,
        "detail": detail,
    }
    if instance is not None:
        body["instance"] = instance
    if field is not None:
        body["field"] = field
    if errors:
        body["errors"] = list(errors)
    if extra:
        body.update(extra)
    return JSONResponse(body, status_code=status, media_type=PROBLEM_JSON, headers=headers)


def field_path(loc: Sequence[Any]) -> str:
    """``("body", "scans", 0, "rssi")`` → ``"body.scans.0.rssi"``."""
    return ".".join(str(p) for p in loc)


async def _http_exception_handler(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    if isinstance(exc, Problem):
        return problem_response(
            exc.status_code,
            detail=str(exc.detail),
            instance=request.url.path,
            code=exc.code,
            title=exc.title,
            field=exc.field,
            errors=exc.errors,
            headers=dict(exc.headers) if exc.headers else None,
            extra=exc.extra,
        )
    detail = exc.detail if isinstance(exc.detail, str) else _TITLES.get(exc.status_code, "Error")
    return problem_response(
        exc.status_code,
        detail=detail,
        instance=request.url.path,
        headers=dict(exc.headers) if exc.headers else None,
    )


#: The status each domain error maps to.
DOMAIN_STATUS: dict[type[DomainError], int] = {
    Forbidden: 403,
    NotFound: 404,
    Conflict: 409,
    InvalidInput: 422,
}


def domain_status(exc: DomainError) -> int:
    """The HTTP status of a domain error (its nearest mapped class; 400 otherwise)."""
    for cls in type(exc).__mro__:
        if cls in DOMAIN_STATUS:
            return DOMAIN_STATUS[cls]
    return 400


async def _domain_handler(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, DomainError)
    return problem_response(
        domain_status(exc),
        detail=exc.detail,
        instance=request.url.path,
        code=exc.code,
        field=exc.field,
        errors=exc.errors,
        extra=exc.extra,
    )


async def _validation_handler(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    errors = []
    for err in exc.errors():
        loc = tuple(err.get("loc", ()))
        errors.append(
            {
                "field": field_path(loc),
                "message": str(err.get("msg", "invalid")),
                "code": str(err.get("type", "invalid")),
            }
        )
    first = errors[0] if errors else {"field": None, "message": "invalid input"}
    detail = f"{first['field']}: {first['message']}" if first["field"] else str(first["message"])
    return problem_response(
        422, detail=detail, instance=request.url.path, field=first["field"], errors=errors
    )


async def _data_error_handler(request: Request, exc: Exception) -> JSONResponse:
    # The database refused a value (e.g. an integer out of its range, a NUL in text):
    # bad input that slipped past validation, so a 422, not a 500.
    log.warning("database refused a value on %s %s: %s", request.method, request.url.path, exc)
    return problem_response(
        422,
        detail="a value is not storable in the database (out of range or invalid)",
        instance=request.url.path,
        code="invalid-value",
    )


async def _operational_handler(request: Request, exc: Exception) -> JSONResponse:
    # A lock not granted in time (SQLite "database is locked" past the busy timeout, a
    # PostgreSQL lock or statement timeout) is transient: 503, retry (binds are idempotent).
    text = str(exc).lower()
    if "locked" in text or "lock timeout" in text or "deadlock" in text or "timeout" in text:
        log.warning("database busy on %s %s: %s", request.method, request.url.path, exc)
        return problem_response(
            503,
            detail="the database is busy; retry shortly",
            instance=request.url.path,
            code="database-busy",
            title="Service unavailable",
            headers={"Retry-After": "1"},
        )
    return await _unhandled_handler(request, exc)


async def _unhandled_handler(request: Request, exc: Exception) -> JSONResponse:
    log.exception("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    return problem_response(500, detail="An unexpected error occurred.", instance=request.url.path)


def install_problem_handlers(app: FastAPI) -> None:
    app.add_exception_handler(StarletteHTTPException, _http_exception_handler)
    app.add_exception_handler(DomainError, _domain_handler)
    app.add_exception_handler(RequestValidationError, _validation_handler)
    app.add_exception_handler(DataError, _data_error_handler)
    app.add_exception_handler(OperationalError, _operational_handler)
    app.add_exception_handler(Exception, _unhandled_handler)
