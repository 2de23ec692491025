"""The SDK's one exception tree; every error carries what it came from.

::

    OilError
    ├── TransportError          network failure, timeout (``.request``)
    └── APIError                an error response (``.status``, ``.problem``, ``.response``)
        ├── BadRequestError         400
        ├── AuthenticationError     401
        ├── PermissionDeniedError   403
        ├── NotFoundError           404
        ├── ConflictError           409
        ├── PayloadTooLargeError    413
        ├── UnsupportedMediaTypeError 415
        ├── ValidationError         422 (``.field`` names the offending input)
        └── ServerError             5xx
"""

from __future__ import annotations

from typing import Any

import httpx


class OilError(Exception):
    """Base of every error raised by the OIL client."""


class TransportError(OilError):
    """The request did not get a response (connection refused, timeout...)."""

    def __init__(self, message: str, *, request: httpx.Request | None = None) -> None:
        super().__init__(message)
        self.request = request


class APIError(OilError):
    """The server answered with an error status; ``problem`` is its problem document."""

    def __init__(self, response: httpx.Response, problem: dict[str, Any]) -> None:
        self.response = response
        self.request = response.request if response is not None else None
        self.status = response.status_code
        self.problem = problem
        self.detail = str(problem.get("detail") or problem.get("title") or response.reason_phrase)
        self.field: str | None = problem.get("field")
        self.code: str | None = str(problem.get("type", "")).rsplit(":", 1)[-1] or None
        super().__init__(f"{self.status} {self.detail}")


class BadRequestError(APIError):
    pass


class AuthenticationError(APIError):
    pass


class PermissionDeniedError(APIError):
    pass


class NotFoundError(APIError):
    pass


class ConflictError(APIError):
    pass


class PayloadTooLargeError(APIError):
    pass


class UnsupportedMediaTypeError(APIError):
    pass


class ValidationError(APIError):
    pass


class ServerError(APIError):
    pass


_BY_STATUS: dict[int, type[APIError]] = {
    400: BadRequestError,
    401: AuthenticationError,
    403: PermissionDeniedError,
    404: NotFoundError,
    409: ConflictError,
    413: PayloadTooLargeError,
    415: UnsupportedMediaTypeError,
    422: ValidationError,
}


def error_for(response: httpx.Response) -> APIError:
    """The exception for an error response (its problem document parsed if present)."""
    try:
        body = response.json()
        problem = body if isinstance(body, dict) else {"detail": str(body)}
    except ValueError:
        problem = {"detail": response.text[:500] or response.reason_phrase}
    cls = _BY_STATUS.get(response.status_code)
    if cls is None:
        cls = ServerError if response.status_code >= 500 else APIError
    return cls(response, problem)
