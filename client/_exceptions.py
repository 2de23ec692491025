"""The SDK's one exception tree; every error carries the request (and response) it came from.

::

    OilError
    ├── NoResponseError             no response: connection refused, timeout (``.request``)
    └── APIError                    an error response (``.status``, ``.problem``, ``.response``)
        ├── BadRequestError             400
        ├── AuthenticationError         401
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
    import httpx


class OilError(Exception):
    """Base of every error raised by the OIL client.

    Raised by a write, it carries the ids the SDK generated for it, so the caller can
    send the very same write again (a replay, never a second copy): ``bind_id`` (by
    ``submit_bind``) and ``scan_ids`` (by ``upload_scans`` and ``submit_bind``'s inline
    scans). ``attempts``: how many requests were made (1 + retries).
    """

    bind_id: uuid.UUID | None = None
    scan_ids: tuple[uuid.UUID, ...] = ()
    attempts: int = 1


class NoResponseError(OilError):
    """The request got no response (connection refused, timeout, network down)."""

    def __init__(self, message: str, *, request: httpx.Request | None = None) -> None:
        super().__init__(message)
        self.request = request


class APIError(OilError):
    """The server answered with an error status; ``problem`` is its problem document."""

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
    """400: the request is malformed."""


class AuthenticationError(APIError):
    """401: no token, or a token the server does not know."""


class PermissionDeniedError(APIError):
    """403: the token may not do this (e.g. an admin endpoint)."""


class NotFoundError(APIError):
    """404: no such building, floor, space or bind."""


class ConflictError(APIError):
    """409: the request contradicts stored state (e.g. a bind id reused with other data)."""


class PayloadTooLargeError(APIError):
    """413: the body exceeds the server's limit."""


class UnsupportedMediaTypeError(APIError):
    """415: the body's content type is not accepted here."""


class UnprocessableEntityError(APIError):
    """422: a well-formed request with an invalid value; ``field`` names it."""


class TooManyRequestsError(APIError):
    """429: slow down (retried like a 5xx, after ``Retry-After`` if the server sent it)."""


class ServerError(APIError):
    """5xx: the server failed (retried for idempotent requests)."""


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
    if cls is None:
        cls = ServerError if response.status_code >= 500 else APIError
    return cls(response, problem)
