"""One request, one transaction: run a unit of work and commit, once more after a lost race.

A unique index is how concurrent writers of the same thing (a replayed bind, a scan id, a
building's first import) find each other: the loser's commit raises ``IntegrityError``.
Rolling back and running the work again then sees the winner's rows, and answers as a
replay or a conflict instead of a 500.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

T = TypeVar("T")


def commit_with_retry(session: Session, work: Callable[[], T]) -> T:
    """Run ``work`` in ``session`` and commit; after an ``IntegrityError`` roll back and run
    it once more; any other failure rolls back and propagates (nothing half-written)."""
    for attempt in (1, 2):
        try:
            result = work()
            session.commit()
            return result
        except IntegrityError:
            session.rollback()
            if attempt == 2:
                raise
        except BaseException:
            session.rollback()
            raise
    raise AssertionError("unreachable")  # pragma: no cover
