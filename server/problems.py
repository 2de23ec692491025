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
from collections.abc import Mapping, Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DataError, DBAPIError, InterfaceError, OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from server.auth import check_token
from server.errors import Conflict, DomainError, Forbidden, InvalidInput, NotFound, TooLarge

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
    503: "Service unavailable",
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


def _unreadable_body(exc: StarletteHTTPException) -> tuple[str, str] | None:
    """(detail, code) when ``exc`` is FastAPI's 400 for a body ``json.loads`` cannot read
    (not UTF-8, a number too long to convert): a 422 naming ``body``, as for any other
    malformed JSON."""
    cause = exc.__cause__
    if exc.status_code != 400 or cause is None:
        return None
    if isinstance(cause, UnicodeDecodeError):
        return f"the body is not valid UTF-8 (byte {cause.start}: {cause.reason})", "invalid-utf8"
    if isinstance(cause, ValueError | RecursionError):
        return f"the body is not readable JSON: {str(cause).split(';')[0]}", "json_invalid"
    return None


async def _http_exception_handler(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    unreadable = _unreadable_body(exc)
    if unreadable is not None:
        if (denied := await _bad_token(request)) is not None:
            return denied
        detail, code = unreadable
        return problem_response(
            422,
            detail=detail,
            instance=request.url.path,
            field="body",
            errors=[{"field": "body", "message": detail, "code": code}],
        )
    if exc.status_code == 415 and (denied := await _bad_token(request)) is not None:
        return denied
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
    TooLarge: 413,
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


_CHALLENGE = {"WWW-Authenticate": 'Bearer realm="oil"'}
#: RFC 6750 §3: an expired token is an ``invalid_token`` with a description.
_EXPIRED_CHALLENGE = {
    "WWW-Authenticate": 'Bearer realm="oil", error="invalid_token", '
    'error_description="the token has expired"'
}
EXPIRED_DETAIL = "the token has expired; ask an administrator for a new one"


def expired_token_problem() -> Problem:
    """The 401 of an expired token (``urn:oil:problem:token-expired``): told apart from an
    unknown or revoked token, which only the holder of the token's secret can see."""
    return Problem(
        401,
        EXPIRED_DETAIL,
        code="token-expired",
        field="header.Authorization",
        headers=_EXPIRED_CHALLENGE,
    )


async def _bad_token(request: Request) -> JSONResponse | None:
    """A 401 when the request carries a bearer token that is unknown, revoked or expired.

    Authentication comes before validation: endpoints that look their token up late
    (binds and scans, in their one worker-thread hop) would otherwise answer a request
    with a wrong token and a bad body with the body's 422. Runs only on the error path.
    """
    raw = request.headers.get("authorization", "")
    scheme, _, token = raw.partition(" ")
    if scheme.lower() != "bearer" or not token.strip() or not request.url.path.startswith("/v1/"):
        return None
    maker = getattr(request.app.state, "read_sessionmaker", None)
    if maker is None:
        return None

    def lookup() -> str:
        with maker() as session:
            return check_token(session, token.strip()).status

    status = await run_in_threadpool(lookup)
    if status == "ok":
        return None
    if status == "expired":
        p = expired_token_problem()
        return problem_response(
            401,
            detail=str(p.detail),
            instance=request.url.path,
            code=p.code,
            field=p.field,
            errors=p.errors,
            headers=dict(p.headers or {}),
        )
    return problem_response(
        401,
        detail="invalid or revoked token",
        instance=request.url.path,
        field="header.Authorization",
        errors=[
            {
                "field": "header.Authorization",
                "message": "invalid or revoked token",
                "code": "unauthenticated",
            }
        ],
        headers=_CHALLENGE,
    )


def _validation_item(err: Mapping[str, Any]) -> dict[str, Any]:
    loc = tuple(err.get("loc", ()))
    if err.get("type") == "json_invalid":
        # FastAPI's loc is ("body", <character offset>): an offset, not an index.
        at = loc[1] if len(loc) > 1 else None
        reason = (err.get("ctx") or {}).get("error") or err.get("msg", "JSON decode error")
        where = f" at character {at}" if at is not None else ""
        return {
            "field": "body",
            "message": f"malformed JSON{where}: {reason}",
            "code": "json_invalid",
        }
    return {
        "field": field_path(loc),
        "message": str(err.get("msg", "invalid")),
        "code": str(err.get("type", "invalid")),
    }


async def _validation_handler(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    if (denied := await _bad_token(request)) is not None:
        return denied
    errors = [_validation_item(err) for err in exc.errors()]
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


#: SQLite errors that say "try again" (a lock not granted in time, the file unreachable);
#: its other OperationalErrors ("no such table", syntax) are bugs, so 500s.
_SQLITE_TRANSIENT = ("locked", "busy", "timeout", "disk i/o", "unable to open")


def database_unavailable(exc: BaseException) -> bool:
    """True if ``exc`` means the database cannot serve now (retry later): a pool timeout,
    a connection refused, lost or invalidated, a statement or lock timeout, a deadlock, a
    SQLite lock not granted within the busy timeout."""
    if isinstance(exc, PoolTimeout):
        return True
    if not isinstance(exc, DBAPIError):
        return False
    if exc.connection_invalidated:
        return True
    if not isinstance(exc, OperationalError | InterfaceError):
        return False
    if type(exc.orig).__module__.startswith("sqlite3"):
        text = str(exc.orig).lower()
        return any(word in text for word in _SQLITE_TRANSIENT)
    return True  # the PostgreSQL driver's OperationalError: connection, timeout, deadlock


def unavailable_response(request: Request, detail: str) -> JSONResponse:
    """503 problem with ``Retry-After: 1`` (binds and scans are idempotent: retry them)."""
    return problem_response(
        503,
        detail=detail,
        instance=request.url.path,
        code="database-unavailable",
        title="Service unavailable",
        headers={"Retry-After": "1"},
    )


async def _operational_handler(request: Request, exc: Exception) -> JSONResponse:
    if database_unavailable(exc):
        log.warning(
            "database unavailable on %s %s: %s",
            request.method,
            request.url.path,
            str(exc).splitlines()[0] if str(exc) else type(exc).__name__,
        )
        return unavailable_response(request, "the database is unavailable; retry shortly")
    return await _unhandled_handler(request, exc)


async def _unhandled_handler(request: Request, exc: Exception) -> JSONResponse:
    log.exception("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    return problem_response(500, detail="An unexpected error occurred.", instance=request.url.path)


def install_problem_handlers(app: FastAPI) -> None:
    app.add_exception_handler(StarletteHTTPException, _http_exception_handler)
    app.add_exception_handler(DomainError, _domain_handler)
    app.add_exception_handler(RequestValidationError, _validation_handler)
    app.add_exception_handler(DataError, _data_error_handler)
    for cls in (OperationalError, InterfaceError, DBAPIError, PoolTimeout):
        app.add_exception_handler(cls, _operational_handler)
    # Any other exception: server.request_log.RequestLogMiddleware answers a 500 problem
    # (an ``Exception`` handler here would run in Starlette's ServerErrorMiddleware, which
    # re-raises, and the server then drops the keep-alive connection).
