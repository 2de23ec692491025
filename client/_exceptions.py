"""The SDK's one exception tree; every error of a request carries the request (and response)
it came from.

::

    OilError
    ├── LocalStorageError           a write the device's outbox could not store (a full
    │                               disk): nothing queued, nothing sent (``.path``)
    ├── NoResponseError             no response: connection refused, timeout (``.request``)
    │   └── UnreadableResponseError     a 2xx the SDK cannot read: not JSON, fields missing
    │                                   (a captive portal's page; ``.response``)
    └── APIError                    an error response (``.status``, ``.problem``, ``.response``)
        ├── BadRequestError             400
        ├── AuthenticationError         401: no token, unknown or revoked
        │   └── TokenExpiredError           401, the token expired (get a new one)
        ├── PermissionDeniedError       403
        ├── NotFoundError               404
        ├── ConflictError               409
        ├── PayloadTooLargeError        413
        ├── UnsupportedMediaTypeError   415
        ├── UnprocessableEntityError    422 (``.field`` names the offending input)
        ├── TooManyRequestsError        429
        └── ServerError                 5xx

Errors of writes also carry ``.bind_id`` / ``.scan_ids`` (the ids to send again) and
``.attempts``.

No name shadows one of httpx's (``httpx.TransportError``) or pydantic's
(``pydantic.ValidationError``): code that imports both never mixes them up.
"""

from __future__ import annotations

import uuid
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pathlib import Path

    import httpx


class OilError(Exception):
    """Base of every error raised by the OIL client.

    Raised by a write, it carries the ids the SDK generated for it, so the caller can
    send the very same write again (a replay, never a second copy): ``bind_id`` (by
    ``submit_bind``) and ``scan_ids`` (by ``upload_scans`` and ``submit_bind``'s inline
    scans). ``attempts``: how many requests were made (1 + retries).

    Examples
    --------
    >>> err = NoResponseError("timeout")
    >>> isinstance(err, OilError), err.attempts, err.bind_id, err.scan_ids
    (True, 1, None, ())
    """

    bind_id: uuid.UUID | None = None
    scan_ids: tuple[uuid.UUID, ...] = ()
    attempts: int = 1


class LocalStorageError(OilError):
    """A write (:meth:`client.OilDevice.submit_bind`, ``upload_scans``, ``submit_survey``,
    ``report_positions``) that could not enter the device's outbox: the disk is full
    (SQLite's ``database or disk is full``, ``OSError`` ENOSPC) or the file cannot be
    written. Nothing was queued and nothing sent: the write is not on the device, so the
    app must keep it (or tell the user) and try again once there is room; ``bind_id`` and
    ``scan_ids`` are the ids to send it again with (a replay if it ever got through).
    The storage error is its ``__cause__``.

    Parameters
    ----------
    message : str
        What could not be stored.
    path : Path or None, default=None
        The outbox file.

    Examples
    --------
    >>> from pathlib import Path
    >>> err = LocalStorageError("outbox full", path=Path("oil-outbox.sqlite3"))
    >>> isinstance(err, OilError), str(err), err.path.name
    (True, 'outbox full', 'oil-outbox.sqlite3')
    """

    def __init__(self, message: str, *, path: Path | None = None) -> None:
        super().__init__(message)
        self.path = path


class NoResponseError(OilError):
    """The request got no response (connection refused, timeout, network down).

    Parameters
    ----------
    message : str
        What failed.
    request : httpx.Request or None, default=None
        The request that got no response.

    Examples
    --------
    >>> import httpx
    >>> req = httpx.Request("GET", "http://127.0.0.1:9/v1/buildings")
    >>> err = NoResponseError("connection refused", request=req)
    >>> str(err), err.request.url.path
    ('connection refused', '/v1/buildings')
    """

    def __init__(self, message: str, *, request: httpx.Request | None = None) -> None:
        super().__init__(message)
        self.request = request


class UnreadableResponseError(NoResponseError):
    """A success response that is not what the OIL server sends: not JSON, or without the
    fields the SDK reads (a captive portal's login page, a proxy's page, a server of another
    version). A kind of :class:`NoResponseError`, so a device treats it as offline: cached
    reads answer from the cache and outbox entries stay queued (a replay later is safe).

    Parameters
    ----------
    message : str
        What could not be read.
    response : httpx.Response
        The response (with its request).

    Examples
    --------
    >>> import httpx
    >>> req = httpx.Request("GET", "http://oil/v1/me")
    >>> r = httpx.Response(200, text="<html>Sign in to the Wi-Fi</html>", request=req)
    >>> err = UnreadableResponseError("not JSON", response=r)
    >>> isinstance(err, NoResponseError), err.response.status_code, err.request.url.path
    (True, 200, '/v1/me')
    """

    def __init__(self, message: str, *, response: httpx.Response) -> None:
        super().__init__(message, request=response.request)
        self.response = response


class APIError(OilError):
    """The server answered with an error status; ``problem`` is its problem document.

    Parameters
    ----------
    response : httpx.Response
        The error response (with its request).
    problem : dict
        Its RFC 9457 problem document: ``detail`` (or ``title``) becomes ``detail``,
        ``field`` the offending input, the last ``:`` part of ``type`` the ``code``.

    Examples
    --------
    >>> import httpx
    >>> req = httpx.Request("GET", "http://oil/v1/buildings/7")
    >>> problem = {"type": "urn:oil:not-found", "title": "Not Found", "detail": "no building 7"}
    >>> err = APIError(httpx.Response(404, json=problem, request=req), problem)
    >>> err.status, err.code, str(err)
    (404, 'not-found', '404 no building 7')
    """

    def __init__(self, response: httpx.Response, problem: dict[str, object]) -> None:
        self.response = response
        self.request = response.request
        self.status = response.status_code
        self.problem = problem
        detail = problem.get("detail") or problem.get("title") or response.reason_phrase
        self.detail = str(detail)
        field = problem.get("field")
        self.field: str | None = str(field) if field is not None else None
        self.code: str | None = str(problem.get("type", "")).rsplit(":", 1)[-1] or None
        super().__init__(f"{self.status} {self.detail}")


class BadRequestError(APIError):
    """400: the request is malformed.

    Examples
    --------
    >>> import httpx
    >>> req = httpx.Request("POST", "http://oil/v1/scans")
    >>> e = error_for(httpx.Response(400, json={"detail": "body is not JSON"}, request=req))
    >>> type(e).__name__, e.status, e.detail
    ('BadRequestError', 400, 'body is not JSON')
    """


class AuthenticationError(APIError):
    """401: no token, or a token the server does not know.

    Examples
    --------
    >>> import httpx
    >>> req = httpx.Request("GET", "http://oil/v1/me")
    >>> e = error_for(httpx.Response(401, json={"detail": "unknown token"}, request=req))
    >>> type(e).__name__, e.status, isinstance(e, APIError)
    ('AuthenticationError', 401, True)
    """


class TokenExpiredError(AuthenticationError):
    """401 ``token-expired``: the token was good but its lifetime is over. Unlike a revoked
    or unknown token (a plain :class:`AuthenticationError`: the server does not say which),
    this asks the app to get a new token and go on (:meth:`client.OilClient.set_token`);
    an :class:`~client.OilDevice`'s outbox keeps what waits meanwhile, for the next flush.

    Examples
    --------
    >>> import httpx
    >>> req = httpx.Request("GET", "http://oil/v1/me")
    >>> problem = {"type": "urn:oil:problem:token-expired", "detail": "the token has expired"}
    >>> e = error_for(httpx.Response(401, json=problem, request=req))
    >>> type(e).__name__, e.code, isinstance(e, AuthenticationError)
    ('TokenExpiredError', 'token-expired', True)
    """


class PermissionDeniedError(APIError):
    """403: the token may not do this (e.g. an admin endpoint).

    Examples
    --------
    >>> import httpx
    >>> req = httpx.Request("POST", "http://oil/v1/buildings")
    >>> e = error_for(httpx.Response(403, json={"detail": "admin only"}, request=req))
    >>> type(e).__name__, e.status, e.detail
    ('PermissionDeniedError', 403, 'admin only')
    """


class NotFoundError(APIError):
    """404: no such building, floor, space or bind.

    Examples
    --------
    >>> import httpx
    >>> req = httpx.Request("GET", "http://oil/v1/buildings/7")
    >>> e = error_for(httpx.Response(404, json={"title": "Not Found"}, request=req))
    >>> type(e).__name__, e.status, e.detail
    ('NotFoundError', 404, 'Not Found')
    """


class ConflictError(APIError):
    """409: the request contradicts stored state (e.g. a bind id reused with other data).

    Examples
    --------
    >>> import httpx
    >>> req = httpx.Request("POST", "http://oil/v1/binds")
    >>> problem = {"type": "urn:oil:bind-conflict", "detail": "bind id reused"}
    >>> e = error_for(httpx.Response(409, json=problem, request=req))
    >>> type(e).__name__, e.status, e.code
    ('ConflictError', 409, 'bind-conflict')
    """


class PayloadTooLargeError(APIError):
    """413: the body exceeds the server's limit.

    Examples
    --------
    >>> import httpx
    >>> req = httpx.Request("POST", "http://oil/v1/scans")
    >>> e = error_for(httpx.Response(413, json={"detail": "body over 1 MiB"}, request=req))
    >>> type(e).__name__, e.status, e.detail
    ('PayloadTooLargeError', 413, 'body over 1 MiB')
    """


class UnsupportedMediaTypeError(APIError):
    """415: the body's content type is not accepted here.

    Examples
    --------
    >>> import httpx
    >>> req = httpx.Request("POST", "http://oil/v1/scans")
    >>> e = error_for(httpx.Response(415, json={"detail": "JSON expected"}, request=req))
    >>> type(e).__name__, e.status, e.detail
    ('UnsupportedMediaTypeError', 415, 'JSON expected')
    """


class UnprocessableEntityError(APIError):
    """422: a well-formed request with an invalid value; ``field`` names it.

    Examples
    --------
    >>> import httpx
    >>> req = httpx.Request("POST", "http://oil/v1/scans")
    >>> problem = {"detail": "out of range", "field": "rssi"}
    >>> e = error_for(httpx.Response(422, json=problem, request=req))
    >>> type(e).__name__, e.status, e.field
    ('UnprocessableEntityError', 422, 'rssi')
    """


class TooManyRequestsError(APIError):
    """429: slow down (retried like a 5xx, after ``Retry-After`` if the server sent it).

    Examples
    --------
    >>> import httpx
    >>> req = httpx.Request("GET", "http://oil/v1/fingerprints")
    >>> e = error_for(httpx.Response(429, json={"detail": "rate limit"}, request=req))
    >>> type(e).__name__, e.status, isinstance(e, ServerError)
    ('TooManyRequestsError', 429, False)
    """


class ServerError(APIError):
    """5xx: the server failed (retried for idempotent requests).

    Examples
    --------
    >>> import httpx
    >>> req = httpx.Request("GET", "http://oil/v1/fingerprints")
    >>> e = error_for(httpx.Response(503, json={"detail": "database down"}, request=req))
    >>> type(e).__name__, e.status, e.detail
    ('ServerError', 503, 'database down')
    """


_BY_STATUS: dict[int, type[APIError]] = {
    400: BadRequestError,
    401: AuthenticationError,
    403: PermissionDeniedError,
    404: NotFoundError,
    409: ConflictError,
    413: PayloadTooLargeError,
    415: UnsupportedMediaTypeError,
    422: UnprocessableEntityError,
    429: TooManyRequestsError,
}


def error_for(response: httpx.Response) -> APIError:
    """The exception for an error response (its problem document parsed if present)."""
    try:
        body = response.json()
        problem: dict[str, object] = (
            {str(k): v for k, v in body.items()} if isinstance(body, dict) else {"detail": body}
        )
    except ValueError:
        problem = {"detail": response.text[:500] or response.reason_phrase}
    cls = _BY_STATUS.get(response.status_code)
    if cls is AuthenticationError and str(problem.get("type", "")).endswith(":token-expired"):
        cls = TokenExpiredError
    if cls is None:
        cls = ServerError if response.status_code >= 500 else APIError
    return cls(response, problem)
