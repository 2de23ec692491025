"""Bind vectors from SQL: a bind's mean vector decoded once per process, then memoised.

A vector is an :data:`oil.organic.bind_matrix.SparseVector` over the pipeline's own
interning of BSSIDs (:class:`oil.organic.bind_matrix.ApColumns`), so the filter's input
matrices are built with array operations only
(:func:`oil.organic.bind_matrix.dense_bind_matrix`).
"""

from __future__ import annotations

import threading
from collections import defaultdict
from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session

from oil.organic.bind_matrix import EMPTY_VECTOR, ApColumns, SparseVector
from server.models import BindRow
from server.organic import queries as q
from server.organic.plan import PlanMemo
from server.services.bind_features import bind_features


@dataclass
class OwnBind:
    """One of the binds a space's examination decides (its vector only on the SQL path)."""

    id: int
    status: str
    cluster: int | None
    mean: SparseVector
    #: an administrator's override (``accept``/``reject``), or None: the filter decides
    override: str | None = None


class VectorStore:
    """Bind vectors by bind UUID (immutable once computed; UUIDs are globally unique),
    bounded: cleared when full."""

    def __init__(self, max_vectors: int = 50_000) -> None:
        self.aps = ApColumns()
        self.max_vectors = max_vectors
        self._by_uuid: dict[Any, SparseVector] = {}
        self._lock = threading.Lock()

    def means(
        self, session: Session, rows: list[tuple[int, Any]], fresh: int | None = None
    ) -> dict[int, SparseVector]:
        """``{bind id: vector}`` for ``(id, uuid)`` rows, decoding JSON only on a miss.

        ``fresh``: the bind of this transaction, never memoised (it may still roll back)."""
        out: dict[int, SparseVector] = {}
        miss: dict[int, Any] = {}
        for bid, u in rows:
            m = self._by_uuid.get(u)
            if m is None:
                miss[bid] = u
            else:
                out[bid] = m
        if not miss:
            return out
        got = dict(session.connection().execute(q.MEANS, {"ids": list(miss)}).all())
        with self._lock:
            if len(self._by_uuid) + len(miss) > self.max_vectors:
                self._by_uuid.clear()
        for bid, u in miss.items():
            mean = got.get(bid)
            if mean is None:  # a bind stored before features existed: compute them now
                mean = bind_features(session, bind=_bind(session, bid)).mean
            out[bid] = self.aps.vector(mean)
            if bid != fresh:
                self._by_uuid[u] = out[bid]
        return out

    def own_bind(self, session: Session, bind_id: int, *, with_vector: bool) -> OwnBind:
        """A bind of this transaction as a record (its vector only if asked)."""
        b = _bind(session, bind_id)
        mean = (
            self.means(session, [(b.id, b.client_uuid)], bind_id)[b.id]
            if with_vector
            else EMPTY_VECTOR
        )
        return OwnBind(b.id, b.status, b.cluster, mean, b.override)

    def space_binds(
        self, session: Session, space_id: int, window: int, fresh: int | None = None
    ) -> list[OwnBind]:
        """The ``window`` newest binds of a space, oldest first, as plain records."""
        rows = list(
            session.connection().execute(q.SPACE_BINDS, {"sid": space_id, "w": window}).all()
        )
        rows.reverse()
        means = self.means(session, [(r[0], r[3]) for r in rows], fresh)
        return [
            OwnBind(bid, status, cluster, means[bid], override)
            for bid, status, cluster, _, override in rows
        ]

    def accepted(
        self, session: Session, space_ids: list[int], per_space: int
    ) -> dict[int, list[tuple[int, SparseVector]]]:
        """The most recent ``per_space`` accepted binds of each space with their vectors,
        in the order of ``space_ids`` (nearest first: ``local_binds`` takes neighbours in
        order), spaces without accepted binds left out."""
        if not space_ids:
            return {}
        rows = session.connection().execute(q.ACCEPTED, {"ids": list(space_ids)}).all()
        picked: dict[int, list[tuple[int, Any]]] = defaultdict(list)
        for sid, bid, u in rows:  # (space_id is not NULL: selected by it)
            if len(picked[sid]) < per_space:  # type: ignore[index]
                picked[sid].append((bid, u))  # type: ignore[index]
        order = [sid for sid in dict.fromkeys(space_ids) if sid in picked]
        means = self.means(session, [r for sid in order for r in picked[sid]])
        return {sid: [(bid, means[bid]) for bid, _ in picked[sid]] for sid in order}

    def context(
        self, session: Session, plan: PlanMemo, building_id: int, exclude: int, per_floor: int
    ) -> list[tuple[int, SparseVector]]:
        """The building's accepted binds outside ``exclude``: the ``per_floor`` most
        recent of every floor (the contrast method's context)."""
        conn = session.connection()
        rows = [
            r
            for fid in plan.floors(session, building_id)
            for r in conn.execute(q.CONTEXT, {"fid": fid, "ex": exclude, "lim": per_floor}).all()
        ]
        means = self.means(session, [(r[0], r[1]) for r in rows])
        return [(bid, means[bid]) for bid, _ in rows]


def accepted_before(session: Session, space_id: int, below: int) -> bool:
    """Whether the space has an accepted bind older than bind ``below`` (outside the
    filter's window)."""
    hit = session.connection().scalar(q.ACCEPTED_BEFORE, {"sid": space_id, "below": below})
    return hit is not None


def space_is_bound(session: Session, space_id: int) -> bool:
    """Whether the space has any accepted bind (a Voronoi site, §3.1.1)."""
    hit = session.connection().scalar(q.ANY_ACCEPTED, {"sid": space_id})
    return hit is not None


def _bind(session: Session, bind_id: int) -> BindRow:
    b = session.get(BindRow, bind_id)
    assert b is not None
    return b
