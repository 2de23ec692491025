"""Domain errors: what services raise (plain exceptions, no HTTP knowledge).

One handler in the HTTP layer (:mod:`server.problems`) maps them to problem documents:
:class:`Forbidden` 403, :class:`NotFound` 404, :class:`Conflict` 409, :class:`TooLarge` 413,
:class:`InvalidInput` 422. ``field`` names the offending input (``body.space``,
``path.building``, ``query.units``...).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


class DomainError(Exception):
    """A request the service refuses; ``detail`` says why, ``field`` names the input."""

    default_code = "error"

    def __init__(
        self,
        detail: str,
        *,
        field: str | None = None,
        code: str | None = None,
        errors: Sequence[dict[str, Any]] | None = None,
        extra: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(detail)
        self.detail = detail
        self.field = field
        self.code = code or self.default_code
        self.errors = (
            list(errors)
            if errors is not None
            else ([{"field": field, "message": detail, "code": self.code}] if field else [])
        )
        self.extra = dict(extra or {})


class Forbidden(DomainError):
    """The caller may see the thing but not do this to it (e.g. no consent given)."""

    default_code = "forbidden"


class NotFound(DomainError):
    """The named thing does not exist (or is not the caller's to see)."""

    default_code = "not-found"


class Conflict(DomainError):
    """The request contradicts the stored state (an id reused, derived state off...)."""

    default_code = "conflict"


class TooLarge(DomainError):
    """The input (or what it expands to: an archive's members) exceeds a size limit."""

    default_code = "too-large"


class InvalidInput(DomainError):
    """The input is well-formed but not acceptable."""

    default_code = "validation"
