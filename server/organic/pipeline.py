"""The organic bind pipeline: one object, built once per app from settings.

For a new bind, inside the transaction that stores it (ARCHITECTURE "How data flows"):

1. serialise: the floor's ``organic_floor_state`` row is taken ``FOR UPDATE``
   (PostgreSQL; SQLite writers are serialised by ``BEGIN IMMEDIATE`` already), so two binds
   of one floor — in particular of one space, whose neighbours are on its floor — are
   filtered one after the other, each seeing the other's committed bind; binds on other
   floors proceed in parallel and meet only on the building's fingerprint-version row,
   incremented last (lock order everywhere: floors by id, then the building row);
2. the bind's features are computed once from its readings (bind vector, §3.2.1; counts);
3. the erroneous-bind filter (:class:`oil.organic.bind_filter.BindFilter`, Algorithm 2)
   re-examines the space's binds against the neighbours' accepted binds
   (:mod:`server.organic.examine`);
4. if the space's accepted cluster changed — an earlier bind of the space changed status,
   or the space became bound — at most ``max_reexamine`` neighbours with binds are
   re-examined, nearest first, without recursion (one bind cannot cascade);
5. fingerprints and Voronoi coverage follow (:mod:`server.organic.derived`).

The caller (:mod:`server.services.ingest`) commits, then calls :meth:`BindPipeline.committed`
or :meth:`BindPipeline.rolled_back` with the same :class:`BindTransaction`, which is all
the state one step hands to the next.
"""

from __future__ import annotations

from collections import defaultdict
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from oil.fingerprint.counts import Features, Readings
from server.models import BindRow, BuildingRow, SpaceRow
from server.organic import queries as q
from server.organic.cache import AcceptedCache, CacheRegistry
from server.organic.config import OrganicConfig
from server.organic.derived import Outcome, finish, lock_building, rebuild_building
from server.organic.diagrams import DiagramMemo
from server.organic.examine import Examined, examine_space, forced_status
from server.organic.inputs import CacheInputs, FilterInputs, SqlInputs
from server.organic.plan import PlanMemo
from server.organic.statuses import StatusLog, StatusWrites, write_deferred
from server.organic.vectors import VectorStore, space_is_bound
from server.services import organic_state as state
from server.services.bind_features import new_bind_features
from server.settings import OrganicSettings


@dataclass(frozen=True)
class CacheUpdate:
    """The accepted-set changes to apply to a cache once the bind's transaction commits."""

    cache: AcceptedCache
    version: int
    changes: StatusLog
    fresh: list[int]


@dataclass
class BindTransaction:
    """One bind's way through the pipeline: what the storing step hands over (the bind,
    the readings it was stored with) and what the pipeline keeps until commit or
    rollback (its status writes, the cache row of the uncommitted bind, the cache update)."""

    bind: BindRow
    readings: Readings | None = None
    writes: StatusWrites = field(default_factory=StatusWrites)
    fresh: AcceptedCache | None = None  #: holds the uncommitted bind's row
    pending: CacheUpdate | None = None
    outcome: Outcome | None = None
    bind_id: int = field(init=False)  #: (read once: a rollback expires the row)

    def __post_init__(self) -> None:
        self.bind_id = self.bind.id


@dataclass
class _First:
    examined: Examined
    cache: AcceptedCache | None
    features: Features


class BindPipeline:
    """Filter, bounded re-examination, fingerprints and coverage for new binds, plus the
    whole-building runs (reclassify, after an import). Holds the per-process memos: the
    per-plan data, the bind vectors and the accepted-bind caches."""

    def __init__(
        self, config: OrganicConfig, *, cache: bool = True, cache_max_binds: int = 200_000
    ) -> None:
        self.config = config
        self.plan = PlanMemo()
        self.diagrams = DiagramMemo()
        self.vectors = VectorStore()
        self.caches = CacheRegistry(enabled=cache, max_binds=cache_max_binds)
        self.sql = SqlInputs(self.vectors, self.plan)

    @classmethod
    def from_settings(cls, settings: OrganicSettings) -> BindPipeline:
        return cls(
            OrganicConfig.from_settings(settings),
            cache=settings.cache,
            cache_max_binds=settings.cache_max_binds,
        )

    def neighbours(self, session: Session, space: SpaceRow) -> list[int]:
        return self.plan.neighbours(
            session, building_id=space.building_id, space_id=space.id, radius=self.config.radius
        )

    # ------------------------------------------------------------------ a new bind
    def on_bind_stored(self, session: Session, tx: BindTransaction) -> Outcome:
        """Steps 1-5 for ``tx.bind`` (same transaction, no commit)."""
        config, bind = self.config, tx.bind
        outcome = tx.outcome = Outcome()
        if bind.space_id is None:
            return outcome
        space = session.get(SpaceRow, bind.space_id)
        assert space is not None
        # Serialise this floor's binds (the state row is loaded only if coverage changes).
        state.lock_floor_state(session, floor_id=space.floor_id)
        first = self._first(session, tx, space)
        outcome.examined.append(space.id)
        ex = first.examined
        to_rebuild = {space.id: space} if ex.changed else {}
        accepted_alone = ex.changed and not ex.flipped and bind.status == "accepted"
        increments = {space.id: first.features} if accepted_alone else {}
        bound = {space.id: (ex.bound_before, ex.bound_after)}
        if ex.flipped and config.enabled:
            self._reexamine(session, tx, space, first.cache, to_rebuild, bound)
        finish(
            session,
            plan=self.plan,
            diagrams=self.diagrams,
            writes=tx.writes,
            building_id=bind.building_id,
            to_rebuild=to_rebuild,
            bound_changes=bound,
            outcome=outcome,
            increments=increments,
        )
        self._hand_over(tx, first.cache, outcome)
        return outcome

    def _first(self, session: Session, tx: BindTransaction, space: SpaceRow) -> _First:
        """Features, neighbours and the first examination (validated after the floor
        lock: the space's and its neighbours' accepted sets are as committed by the binds
        before us)."""
        bind = tx.bind
        feat = new_bind_features(session, bind_id=bind.id, readings=tx.readings)
        nbr_ids = self.neighbours(session, space)
        building = session.get(BuildingRow, space.building_id)
        validated: AbstractContextManager[AcceptedCache | None] = (
            self.caches.validated(session, building)
            if building is not None and self.config.enabled
            else nullcontext(None)
        )
        with validated as cache:
            inputs: FilterInputs = self.sql
            if cache is not None:
                tx.fresh = cache
                inputs = CacheInputs(cache, fresh=(bind.id, feat.mean))
            ex = examine_space(
                session,
                space=space,
                config=self.config,
                inputs=inputs,
                writes=tx.writes,
                nbr_ids=nbr_ids,
                new_bind_id=bind.id,
                defer_new=True,
            )
        return _First(ex, cache, feat)

    def _reexamine(
        self,
        session: Session,
        tx: BindTransaction,
        space: SpaceRow,
        cache: AcceptedCache | None,
        to_rebuild: dict[int, SpaceRow],
        bound: dict[int, tuple[bool, bool]],
    ) -> None:
        """Step 4: the nearest neighbours with binds, at most ``max_reexamine``."""
        write_deferred(session, tx.writes)
        session.flush()  # the reads below see this transaction's statuses
        nbr_ids = self.neighbours(session, space)
        with_binds = set(session.connection().scalars(q.WITH_BINDS, {"ids": nbr_ids}))
        todo = [s for s in nbr_ids if s in with_binds][: self.config.max_reexamine]
        # The neighbours' rows in one SELECT (not a look-up each).
        loaded = {sp.id: sp for sp in session.scalars(q.SPACES, {"ids": todo})} if todo else {}
        with cache.locked() if cache is not None else nullcontext():
            # From the cache with this transaction's status writes over it, or from SQL.
            inputs: FilterInputs = self.sql
            if cache is not None and cache.version >= 0:
                inputs = CacheInputs(cache, extra={tx.bind_id: cache.fresh_rows[tx.bind_id]})
            for sid in todo:
                nsp = loaded[sid]
                ex = examine_space(
                    session,
                    space=nsp,
                    config=self.config,
                    inputs=inputs,
                    writes=tx.writes,
                    nbr_ids=self.neighbours(session, nsp),
                )
                assert tx.outcome is not None
                tx.outcome.examined.append(sid)
                if ex.changed:  # (never recurses: its own neighbours are not re-examined)
                    to_rebuild[sid] = nsp
                    bound[sid] = (ex.bound_before, ex.bound_after)

    def _hand_over(self, tx: BindTransaction, cache: AcceptedCache | None, out: Outcome) -> None:
        """What the cache learns after commit; or, nothing changed, the fresh row dropped."""
        if cache is None:
            return
        if out.status_changes:
            tx.pending = CacheUpdate(
                cache, out.fingerprint_version, out.status_changes, [tx.bind_id]
            )
            return
        with cache.locked():
            cache.pop_fresh(tx.bind_id)
        tx.fresh = None

    def committed(self, tx: BindTransaction) -> None:
        """After the bind's commit: its accepted-set changes go into the cache, if the
        cache is at the version just before this transaction's (else the next bind
        fetches them); its floors' new Voronoi diagrams go into the memo. Never raises for
        the bind's sake: the bind is stored."""
        tx.fresh = None
        for d in tx.outcome.diagrams if tx.outcome is not None else ():
            self.diagrams.put(d)
        up, tx.pending = tx.pending, None
        if up is None:
            return
        with up.cache.locked() as cache:
            rows = {bid: r for bid in up.fresh if (r := cache.pop_fresh(bid)) is not None}
            if cache.version != up.version - 1:
                return
            if any(
                status == "accepted" and bid not in cache.row_of and bid not in rows
                for bid, (_, status) in up.changes.items()
            ):
                return  # a vector we do not hold: the next bind's delta fetch brings it
            for bid, (sid, status) in up.changes.items():
                if status == "accepted" and bid not in cache.row_of:
                    cache.row_of[bid] = rows[bid]
                cache.set_status(bid, sid, status == "accepted")
            cache.version = up.version

    def rolled_back(self, tx: BindTransaction) -> None:
        """The bind's transaction rolled back: its uncommitted row is nobody's."""
        tx.pending = None
        held, tx.fresh = tx.fresh, None
        if held is not None:
            with held.locked() as cache:
                cache.pop_fresh(tx.bind_id)

    # ------------------------------------------------------------------ whole buildings
    def _examine_all(
        self, session: Session, writes: StatusWrites, space_ids: list[int], config: OrganicConfig
    ) -> None:
        for sid in space_ids:
            sp = session.get(SpaceRow, sid)
            assert sp is not None
            examine_space(
                session,
                space=sp,
                config=config,
                inputs=self.sql,
                writes=writes,
                nbr_ids=self.plan.neighbours(
                    session, building_id=sp.building_id, space_id=sp.id, radius=config.radius
                ),
            )

    def reclassify(
        self, session: Session, *, building: BuildingRow, config: OrganicConfig | None = None
    ) -> dict[str, Any]:
        """Re-run the filter over every space of ``building`` with binds (each space's
        newest ``max_space_binds``, as on a new bind; one pass, spaces in id order), then
        rebuild its fingerprints and coverage. Does not commit. ``config``: instead of
        the pipeline's (``oil admin reclassify --method``)."""
        config = config or self.config
        writes = StatusWrites()
        floors = lock_building(session, building=building)
        statuses = select(BindRow.id, BindRow.status).where(BindRow.building_id == building.id)
        before = dict(session.execute(statuses).all())
        space_ids = sorted(
            sid
            for sid in session.scalars(
                select(BindRow.space_id)
                .where(BindRow.building_id == building.id, BindRow.space_id.is_not(None))
                .distinct()
            )
            if sid is not None
        )
        self._examine_all(session, writes, space_ids, config)
        session.flush()
        after = dict(session.execute(statuses).all())
        out = rebuild_building(session, writes=writes, building=building, floors=floors)
        counts: dict[str, int] = defaultdict(int)
        for s in after.values():
            counts[s] += 1
        return {
            "building": building.name,
            "spaces_examined": len(space_ids),
            "binds": len(after),
            "changed": sum(1 for k, v in after.items() if before.get(k) != v),
            "statuses": dict(sorted(counts.items())),
            "fingerprints_changed": len(out.fingerprints_changed),
            "fingerprint_version": out.fingerprint_version,
            "coverage_floors_changed": len(out.coverage_floors),
            "method": config.method,
        }

    def set_override(self, session: Session, *, bind: BindRow, override: str | None) -> Outcome:
        """An administrator's override of ``bind`` (``accept``/``reject``; None: back to
        the filter), then its space re-examined (the bind decided even when outside the
        window), its fingerprint rebuilt and its floor's coverage updated, in the
        caller's transaction (no commit; then :meth:`remember`)."""
        outcome = Outcome()
        space = session.get(SpaceRow, bind.space_id) if bind.space_id is not None else None
        if space is None:  # orphaned: no space, no fingerprint; the status follows
            details = dict(bind.filter_details or {})
            verdict = details.pop("filter_status", bind.status)
            details.pop("override", None)
            if override:
                details.update(override=override, filter_status=verdict)
            bind.override, bind.filter_details = override, details
            bind.status = forced_status(override, verdict)
            session.flush()
            return outcome
        state.lock_floor_state(session, floor_id=space.floor_id)
        was = space_is_bound(session, space.id)
        bind.override = override
        session.flush()
        writes = StatusWrites()
        examine_space(
            session,
            space=space,
            config=self.config,
            inputs=self.sql,
            writes=writes,
            nbr_ids=self.neighbours(session, space),
            new_bind_id=bind.id,  # (decided, and its row written, whatever the window)
        )
        session.flush()
        finish(
            session,
            plan=self.plan,
            diagrams=self.diagrams,
            writes=writes,
            building_id=bind.building_id,
            to_rebuild={space.id: space},
            bound_changes={space.id: (was, space_is_bound(session, space.id))},
            outcome=outcome,
        )
        return outcome

    def remember(self, outcome: Outcome) -> None:
        """After an override's commit: its floors' new Voronoi diagrams into the memo."""
        for d in outcome.diagrams:
            self.diagrams.put(d)

    def after_import(self, session: Session, building: BuildingRow) -> Outcome:
        """After a floor-plan import: fingerprints follow the re-linked binds (statuses are
        kept; binds never examined are examined), tombstones for spaces that disappeared,
        and each floor's Voronoi diagram recomputed."""
        writes = StatusWrites()
        floors = lock_building(session, building=building)
        pending = {
            sid
            for sid in session.scalars(
                select(BindRow.space_id).where(
                    BindRow.building_id == building.id,
                    BindRow.space_id.is_not(None),
                    BindRow.status == "pending",
                )
            )
            if sid is not None
        }
        self._examine_all(session, writes, sorted(pending), self.config)
        return rebuild_building(session, writes=writes, building=building, floors=floors)
