"""Where an examination reads the filter's inputs from: SQL or the accepted-bind cache.

Both implement :class:`FilterInputs`: the space's window of binds, and the three groups
the filter compares (the space's binds, the neighbours' accepted binds, the building
context for the contrast method), with this transaction's status writes seen over the
committed state.
"""

from __future__ import annotations

from itertools import pairwise
from typing import Protocol

import numpy as np
from sqlalchemy.orm import Session

from oil.organic.bind_filter import Binds
from oil.organic.bind_matrix import EMPTY_VECTOR, SparseVector, dense_bind_matrix
from oil.organic.bind_vector import UNHEARD_DBM
from server.models import BindRow, SpaceRow
from server.organic import queries as q
from server.organic.cache import AcceptedCache
from server.organic.config import OrganicConfig
from server.organic.plan import PlanMemo
from server.organic.statuses import StatusWrites
from server.organic.vectors import OwnBind, VectorStore
from server.services.bind_features import bind_features

#: (the space's binds, ``{neighbour id: its accepted binds}``, the context or None)
Groups = tuple[Binds, dict[str, Binds], Binds | None]


class FilterInputs(Protocol):
    """The binds an examination decides and compares."""

    def own_binds(
        self, session: Session, space_id: int, window: int, new_bind_id: int | None
    ) -> list[OwnBind]:
        """The ``window`` newest binds of the space, oldest first."""
        ...

    def new_bind(self, session: Session, bind_id: int) -> OwnBind:
        """This transaction's bind as a record (when outside the window)."""
        ...

    def groups(
        self,
        session: Session,
        *,
        space: SpaceRow,
        own: list[OwnBind],
        nbr_ids: list[int],
        config: OrganicConfig,
        writes: StatusWrites,
    ) -> Groups:
        """The filter's three inputs."""
        ...


class SqlInputs:
    """Everything read from SQL (what the transaction sees, its writes included)."""

    def __init__(self, vectors: VectorStore, plan: PlanMemo) -> None:
        self.vectors = vectors
        self.plan = plan

    def own_binds(
        self, session: Session, space_id: int, window: int, new_bind_id: int | None
    ) -> list[OwnBind]:
        return self.vectors.space_binds(session, space_id, window, new_bind_id)

    def new_bind(self, session: Session, bind_id: int) -> OwnBind:
        return self.vectors.own_bind(session, bind_id, with_vector=True)

    def groups(
        self,
        session: Session,
        *,
        space: SpaceRow,
        own: list[OwnBind],
        nbr_ids: list[int],
        config: OrganicConfig,
        writes: StatusWrites,
    ) -> Groups:
        nb_rows = self.vectors.accepted(session, nbr_ids, config.max_neighbour_binds)
        own_rows = [(b.id, b.mean) for b in own]
        ctx_rows: list[tuple[int, SparseVector]] | None = None
        if config.method == "contrast":
            ctx_rows = self.vectors.context(
                session, self.plan, space.building_id, space.id, config.context_per_floor
            )
        # One matrix for everything, sliced per group (no per-neighbour matrix building).
        groups = [own_rows, *nb_rows.values()] + ([ctx_rows] if ctx_rows is not None else [])
        flat = [r for g in groups for r in g]
        ids = tuple(r[0] for r in flat)
        full = dense_bind_matrix([r[1] for r in flat])
        cuts = np.cumsum([0] + [len(g) for g in groups])
        parts = [Binds(ids[a:b], full[a:b]) for a, b in pairwise(cuts.tolist())]
        nbr = {str(sid): parts[1 + k] for k, sid in enumerate(nb_rows)}
        return parts[0], nbr, (parts[-1] if ctx_rows is not None else None)


class CacheInputs:
    """Neighbour and context binds from a validated cache (its lock held by the caller).

    ``fresh``: the new bind of this transaction and its vector (it gets a row of its
    own); ``extra``: rows of this transaction's uncommitted binds (re-examinations)."""

    def __init__(
        self,
        cache: AcceptedCache,
        *,
        fresh: tuple[int, dict[str, float] | None] | None = None,
        extra: dict[int, int] | None = None,
    ) -> None:
        self.cache = cache
        self.fresh = fresh
        self.extra = extra

    def own_binds(
        self, session: Session, space_id: int, window: int, new_bind_id: int | None
    ) -> list[OwnBind]:
        rows = session.connection().execute(q.OWN, {"sid": space_id, "w": window}).all()
        return [
            OwnBind(bid, st, cluster, EMPTY_VECTOR, ov) for bid, st, cluster, ov in reversed(rows)
        ]

    def new_bind(self, session: Session, bind_id: int) -> OwnBind:
        b = session.get(BindRow, bind_id)
        assert b is not None
        return OwnBind(b.id, b.status, b.cluster, EMPTY_VECTOR, b.override)

    def _hold_own(self, session: Session, own: list[OwnBind], extra: dict[int, int]) -> None:
        """Rows for the space's binds the cache does not hold yet (rejected ones)."""
        cache = self.cache
        missing = [b.id for b in own if b.id not in extra and b.id not in cache.row_of]
        if not missing:
            return
        got = dict(session.connection().execute(q.MEANS, {"ids": missing}).all())
        for bid in missing:
            m = got.get(bid)
            if m is None:
                row = session.get(BindRow, bid)
                assert row is not None
                m = bind_features(session, bind=row).mean
            cache.add_row(bid, m)

    def groups(
        self,
        session: Session,
        *,
        space: SpaceRow,
        own: list[OwnBind],
        nbr_ids: list[int],
        config: OrganicConfig,
        writes: StatusWrites,
    ) -> Groups:
        """Over the columns heard by the space's and neighbours' binds (the context's
        Eq. 3.2 norms are of its full rows)."""
        cache, ov = self.cache, writes.by_space()
        extra = dict(self.extra or {})
        if self.fresh is not None:
            extra[self.fresh[0]] = cache.add_fresh(*self.fresh)
        self._hold_own(session, own, extra)
        nb = cache.neighbour_rows(nbr_ids, config.max_neighbour_binds, ov, extra)
        own_rows = [cache.row(b.id, extra) for b in own]
        local = np.asarray(own_rows + [r for v in nb.values() for r in v], dtype=np.int64)
        x = cache.m.mat[local]
        cols = np.flatnonzero((x > UNHEARD_DBM).any(axis=0))
        x = x[:, cols]
        binds = Binds(tuple(b.id for b in own), x[: len(own)])
        nbr: dict[str, Binds] = {}
        at = len(own)
        for sid, rows in nb.items():
            nbr[str(sid)] = Binds(tuple(range(len(rows))), x[at : at + len(rows)])
            at += len(rows)
        context = None
        if config.method == "contrast":
            cids, crows = cache.context_rows(space.id, config.context_per_floor, ov, extra)
            context = Binds(
                tuple(cids.tolist()),
                cache.m.mat[np.ix_(crows, cols)],
                stats=(cache.m.sq[crows], cache.m.nh[crows]),
            )
        return binds, nbr, context
