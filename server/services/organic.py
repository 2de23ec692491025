"""The organic bind pipeline, run inside the transaction that stores a bind.

Registered as a hook of :data:`server.services.binds.AFTER_BIND_STORED`; for a new bind
(ARCHITECTURE "How data flows", issue 5 §1):

1. serialise: the floor's ``organic_floor_state`` row is taken ``FOR UPDATE``
   (PostgreSQL; SQLite writers are serialised by ``BEGIN IMMEDIATE`` already), so two binds
   of one floor — in particular of one space, whose neighbours are on its floor — are
   filtered one after the other, each seeing the other's committed bind; binds on other
   floors proceed in parallel and meet only on the building's fingerprint-version row,
   incremented last (lock order everywhere: floors by id, then the building row);
2. the bind's features are computed once from its scans (bind vector, §3.2.1; counts);
3. the erroneous-bind filter (:class:`oil.organic.bind_filter.BindFilter`, Algorithm 2)
   re-examines all binds of the space against the neighbours' accepted binds; statuses,
   clusters and the filter's reason are stored on every bind of the space;
4. if the space's accepted cluster changed — an earlier bind of the space changed status,
   or the space became bound — at most ``max_reexamine`` neighbours with binds are
   re-examined, nearest first, without recursion (bounded: one bind cannot cascade). A new
   bind that simply joins the accepted cluster leaves the neighbours' evidence as it was;
5. the fingerprints of the spaces whose accepted set changed are rebuilt from their
   accepted binds only, stamped with the next building fingerprint version;
6. spaces that became bound (or lost their last accepted bind) update the floor's
   discrete Voronoi diagram incrementally (:mod:`server.services.coverage`).

Everything commits with the bind, or nothing does. :func:`reclassify` re-runs the filter
over a whole building (``oil admin reclassify``, ``POST /v1/admin/buildings/{b}/reclassify``);
:func:`after_import` rebuilds fingerprints and coverage after a floor-plan import.
"""

from __future__ import annotations

import os
import threading
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any

import numpy as np
from sqlalchemy import bindparam, or_, select, update
from sqlalchemy.orm import Session
from sqlalchemy.orm.util import identity_key

from oil.organic.bind_filter import BindFilter, Binds, Decision
from oil.organic.bind_vector import UNHEARD_DBM
from server.models import (
    BindFeatureRow,
    BindRow,
    BuildingRow,
    FloorRow,
    PortalRow,
    SpaceRow,
)
from server.services import coverage as cov
from server.services import fingerprints as fps

# --------------------------------------------------------------------------- config


@dataclass(frozen=True)
class OrganicConfig:
    """Filter parameters: the thesis's d*, radius and re-examination bound (§3.2), with the
    contrast method by default (``OIL_FILTER_METHOD=thesis`` for Algorithm 2 as written).

    Environment: ``OIL_FILTER_METHOD`` (thesis|contrast), ``OIL_FILTER_D_STAR`` (dB),
    ``OIL_FILTER_RADIUS`` (m), ``OIL_FILTER_MARGIN`` (dB), ``OIL_FILTER_MAX_REEXAMINE``,
    ``OIL_FILTER_ENABLED`` (0 accepts every bind: fingerprints from all binds).
    """

    method: str = "contrast"  # "thesis" = Algorithm 2 as written (see docs/organic-service.md)
    d_star: float = 12.0  # §3.2.2, equal priors
    radius: float = 20.0  # neighbours: same floor within this many metres, or by portal
    margin: float = 3.0  # contrast method, dB (oil.organic.bind_filter default)
    max_reexamine: int = 8
    enabled: bool = True
    #: Neighbours' accepted binds used per neighbour (most recent first), to bound the work.
    max_neighbour_binds: int = 20
    #: Contrast context: accepted binds of the whole building, at most this many (most
    #: recent) per floor, so wrong-floor binds are caught and per-bind work stays bounded.
    context_per_floor: int = 200

    @classmethod
    def from_env(cls) -> OrganicConfig:
        e = os.environ.get
        return cls(
            method=e("OIL_FILTER_METHOD", cls.method),
            d_star=float(e("OIL_FILTER_D_STAR", cls.d_star)),
            radius=float(e("OIL_FILTER_RADIUS", cls.radius)),
            margin=float(e("OIL_FILTER_MARGIN", cls.margin)),
            max_reexamine=int(e("OIL_FILTER_MAX_REEXAMINE", cls.max_reexamine)),
            context_per_floor=int(e("OIL_FILTER_CONTEXT_PER_FLOOR", cls.context_per_floor)),
            enabled=e("OIL_FILTER_ENABLED", "1").lower() not in ("0", "false", "no"),
        )

    def bind_filter(self) -> BindFilter:
        return BindFilter(
            d_star=self.d_star,
            radius=self.radius,
            method=self.method,
            margin=self.margin,
            max_reexamine=self.max_reexamine,
        )


CONFIG = OrganicConfig.from_env()


# --------------------------------------------------------------------------- neighbours


def neighbours(session: Session, *, space: SpaceRow, radius: float) -> list[int]:
    """Spaces on the same floor within ``radius`` of ``space``'s centroid, or linked to it
    by a horizontal portal, nearest first (ids)."""
    rows = (
        session.connection()
        .execute(
            select(SpaceRow.id, SpaceRow.centroid_x, SpaceRow.centroid_y).where(
                SpaceRow.floor_id == space.floor_id,
                SpaceRow.id != space.id,
                SpaceRow.centroid_x.between(space.centroid_x - radius, space.centroid_x + radius),
                SpaceRow.centroid_y.between(space.centroid_y - radius, space.centroid_y + radius),
            )
        )
        .all()
    )
    linked = (
        session.connection()
        .execute(
            select(PortalRow.source_id, PortalRow.target_id).where(
                PortalRow.portal_class == "horizontal",
                or_(PortalRow.source_id == space.id, PortalRow.target_id == space.id),
            )
        )
        .all()
    )
    link_ids = {a if b == space.id else b for a, b in linked} - {space.id}
    dist: dict[int, float] = {}
    for sid, x, y in rows:
        d = float(np.hypot(x - space.centroid_x, y - space.centroid_y))
        if d <= radius:
            dist[sid] = d
    missing = link_ids - set(dist)
    if missing:
        for sid, x, y in (
            session.connection()
            .execute(
                select(SpaceRow.id, SpaceRow.centroid_x, SpaceRow.centroid_y).where(
                    SpaceRow.id.in_(missing)
                )
            )
            .all()
        ):
            dist[sid] = float(np.hypot(x - space.centroid_x, y - space.centroid_y))
    return [s for s, _ in sorted(dist.items(), key=lambda kv: (kv[1], kv[0]))]


_NEIGHBOURS: dict[tuple[int, int, int, float], list[int]] = {}
_NEIGHBOURS_MAX = 200_000


def cached_neighbours(session: Session, *, space: SpaceRow, radius: float) -> list[int]:
    """:func:`neighbours`, memoised per (building, plan version, space, radius): the
    neighbourhood is a function of the plan alone, and every re-import bumps the version."""
    b = session.get(BuildingRow, space.building_id)
    key = (space.building_id, b.plan_version if b else -1, space.id, float(radius))
    hit = _NEIGHBOURS.get(key)
    if hit is None:
        if len(_NEIGHBOURS) >= _NEIGHBOURS_MAX:
            _NEIGHBOURS.clear()
        hit = _NEIGHBOURS[key] = neighbours(session, space=space, radius=radius)
    return list(hit)


# --------------------------------------------------------------------------- vectors


# Statements built once (bound parameters): no expression building per bind.
_Q_MEANS = select(BindFeatureRow.bind_id, BindFeatureRow.mean).where(
    BindFeatureRow.bind_id.in_(bindparam("ids", expanding=True))
)
_Q_SPACE_BINDS = (
    select(BindRow.id, BindRow.status, BindRow.cluster, BindRow.client_uuid)
    .where(BindRow.space_id == bindparam("sid"))
    .order_by(BindRow.id)
)
_Q_ACCEPTED = (
    select(BindRow.space_id, BindRow.id, BindRow.client_uuid)
    .where(BindRow.space_id.in_(bindparam("ids", expanding=True)), BindRow.status == "accepted")
    .order_by(BindRow.id.desc())
)
#: Contrast context, per floor of the building: that floor's ``lim`` most recent accepted
#: binds outside the space (one index walk per floor, stopping at ``lim``: bounded per bind
#: however large the database grows; wrong-floor binds meet their true floor's binds, as
#: in the science method's building-wide context).
_Q_CONTEXT = (
    select(BindRow.id, BindRow.client_uuid)
    .join(SpaceRow, SpaceRow.id == BindRow.space_id)
    .where(
        SpaceRow.floor_id == bindparam("fid"),
        BindRow.status == "accepted",
        BindRow.space_id != bindparam("ex"),
    )
    .order_by(BindRow.id.desc())
    .limit(bindparam("lim"))
)
_Q_FLOORS = (
    select(FloorRow.id).where(FloorRow.building_id == bindparam("bid")).order_by(FloorRow.id)
)
_Q_WITH_BINDS = (
    select(BindRow.space_id)
    .where(BindRow.space_id.in_(bindparam("ids", expanding=True)))
    .distinct()
)


#: A bind vector as (global AP column ids, dBm): the AP ids are this process's own
#: interning of BSSIDs (:data:`_AP`), so matrices are built with array operations only.
Vec = tuple[np.ndarray, np.ndarray]
_AP: dict[str, int] = {}
_AP_LOCK = threading.Lock()  # interning must hand out each id once (threads of a worker)
_EMPTY: Vec = (np.zeros(0, dtype=np.int64), np.zeros(0))


def _vec(mean: dict[str, float] | None) -> Vec:
    """A bind's mean vector ``{bssid: dBm}`` as interned columns and values."""
    if not mean:
        return _EMPTY
    with _AP_LOCK:
        cols = np.fromiter(
            (_AP.setdefault(a, len(_AP)) for a in mean), dtype=np.int64, count=len(mean)
        )
    return cols, np.fromiter(mean.values(), dtype=float, count=len(mean))


def _matrix(rows: list[tuple[int, Vec]]) -> Binds:
    """Bind vectors over the union of their APs (§3.2.1: -100 dBm for unheard APs)."""
    ids = tuple(r[0] for r in rows)
    if not rows:
        return Binds(ids, np.full((0, 0), UNHEARD_DBM))
    lens = np.fromiter((len(v[0]) for _, v in rows), dtype=np.int64, count=len(rows))
    cols = np.concatenate([v[0] for _, v in rows])
    vals = np.concatenate([v[1] for _, v in rows])
    uniq, local = np.unique(cols, return_inverse=True)
    mat = np.full((len(rows), len(uniq)), UNHEARD_DBM)
    mat[np.repeat(np.arange(len(rows)), lens), local.ravel()] = vals
    return Binds(ids, mat)


@dataclass
class _OwnBind:
    id: int
    status: str
    cluster: int | None
    mean: Vec


#: Bind vectors by bind UUID (immutable once computed; UUIDs are globally unique, so the
#: memo is safe across databases). Bounded: cleared when full.
_MEANS: dict[Any, Vec] = {}
_MEANS_MAX = 50_000


def _means(
    session: Session, rows: list[tuple[int, Any]], fresh: int | None = None
) -> dict[int, Vec]:
    """``{bind id: mean vector}`` for ``(id, uuid)`` rows, decoding JSON only on a miss.

    ``fresh``: the bind of this transaction, never memoised (it may still roll back)."""
    out: dict[int, Vec] = {}
    miss: dict[int, Any] = {}
    for bid, u in rows:
        m = _MEANS.get(u)
        if m is None:
            miss[bid] = u
        else:
            out[bid] = m
    if miss:
        got = dict(session.connection().execute(_Q_MEANS, {"ids": list(miss)}).all())
        if len(_MEANS) + len(miss) > _MEANS_MAX:
            _MEANS.clear()
        for bid, u in miss.items():
            m = got.get(bid)
            if m is None:  # a bind stored before features existed: compute them now
                m = fps.bind_features(session, bind=session.get(BindRow, bid)).mean
            out[bid] = _vec(m)
            if bid != fresh:
                _MEANS[u] = out[bid]
    return out


def _space_binds(session: Session, space_id: int, fresh: int | None = None) -> list[_OwnBind]:
    """The binds of a space as plain records (Core: no ORM objects to build and flush)."""
    rows = session.connection().execute(_Q_SPACE_BINDS, {"sid": space_id}).all()
    means = _means(session, [(r[0], r[3]) for r in rows], fresh)
    return [_OwnBind(bid, status, cluster, means[bid]) for bid, status, cluster, _ in rows]


def _store_statuses(session: Session, changes: list[dict[str, Any]]) -> None:
    """Write status/cluster/details; ORM objects already in the session (the new bind)
    are updated in place, the others with one executemany UPDATE by primary key."""
    bulk = []
    for ch in changes:
        obj = session.identity_map.get(identity_key(BindRow, ch["id"]))
        if obj is not None:
            obj.status, obj.cluster, obj.filter_details = (
                ch["status"],
                ch["cluster"],
                ch["filter_details"],
            )
        else:
            bulk.append(ch)
    if bulk:
        session.execute(update(BindRow), bulk)


def _accepted_means(
    session: Session, space_ids: list[int], per_space: int
) -> dict[int, list[tuple[int, Vec]]]:
    """The most recent ``per_space`` accepted binds of each space, with their vectors."""
    if not space_ids:
        return {}
    rows = session.connection().execute(_Q_ACCEPTED, {"ids": list(space_ids)}).all()
    picked: dict[int, list[tuple[int, Any]]] = defaultdict(list)
    for sid, bid, u in rows:
        if len(picked[sid]) < per_space:
            picked[sid].append((bid, u))
    means = _means(session, [r for v in picked.values() for r in v])
    return {sid: [(bid, means[bid]) for bid, _ in v] for sid, v in picked.items()}


_FLOORS: dict[tuple[int, int], list[int]] = {}


def _building_floors(session: Session, building_id: int) -> list[int]:
    """Floor ids of a building, memoised per plan version (every re-import bumps it)."""
    b = session.get(BuildingRow, building_id)
    key = (building_id, b.plan_version if b else -1)
    hit = _FLOORS.get(key)
    if hit is None:
        if len(_FLOORS) > 10_000:
            _FLOORS.clear()
        hit = _FLOORS[key] = list(session.connection().scalars(_Q_FLOORS, {"bid": building_id}))
    return hit


def _building_context(
    session: Session, building_id: int, exclude: int, per_floor: int
) -> list[tuple[int, Vec]]:
    """The building's accepted binds outside ``exclude``: the ``per_floor`` most recent
    of every floor (contrast context)."""
    conn = session.connection()
    rows = [
        r
        for fid in _building_floors(session, building_id)
        for r in conn.execute(_Q_CONTEXT, {"fid": fid, "ex": exclude, "lim": per_floor}).all()
    ]
    means = _means(session, [(r[0], r[1]) for r in rows])
    return [(bid, means[bid]) for bid, _ in rows]


# --------------------------------------------------------------------------- examine


@dataclass
class Examined:
    space_id: int
    changed: bool  #: the accepted set differs from before (a new bind counts as not accepted)
    bound_before: bool
    bound_after: bool
    decision: Decision | None = None
    flipped: bool = False  #: an earlier bind changed status, or the space became bound


def examine_space(
    session: Session,
    *,
    space: SpaceRow,
    config: OrganicConfig,
    new_bind_id: int | None = None,
    nbr_ids: list[int] | None = None,
) -> Examined:
    """Run the filter over all binds of ``space``, store statuses and clusters."""
    own = _space_binds(session, space.id, new_bind_id)
    before = {b.id for b in own if b.status == "accepted" and b.id != new_bind_id}
    if not own:
        return Examined(space.id, False, False, False)
    if not config.enabled:
        _store_statuses(
            session,
            [
                {
                    "id": b.id,
                    "status": "accepted",
                    "cluster": 0,
                    "filter_details": {"reason": "filter-disabled"},
                }
                for b in own
                if b.status != "accepted" or b.id == new_bind_id
            ],
        )
        after = {b.id for b in own}
        return Examined(space.id, after != before, bool(before), True, None, not before)
    if nbr_ids is None:
        nbr_ids = cached_neighbours(session, space=space, radius=config.radius)
    nb_rows = _accepted_means(session, nbr_ids, config.max_neighbour_binds)
    own_rows = [(b.id, b.mean) for b in own]
    ctx_rows: list[tuple[int, Vec]] | None = None
    if config.method == "contrast":
        ctx_rows = _building_context(session, space.building_id, space.id, config.context_per_floor)
    # One matrix for everything, sliced per group (no per-neighbour matrix building).
    groups = [own_rows, *nb_rows.values()] + ([ctx_rows] if ctx_rows is not None else [])
    full = _matrix([r for g in groups for r in g])
    cuts = np.cumsum([0] + [len(g) for g in groups])
    parts = [Binds(full.ids[a:b], full.vectors[a:b]) for a, b in pairwise(cuts.tolist())]
    binds = parts[0]
    nbr = {str(sid): parts[1 + k] for k, sid in enumerate(nb_rows)}
    context = parts[-1] if ctx_rows is not None else None
    decision = config.bind_filter().examine(str(space.id), binds, nbr, context)
    scores = decision.scores
    changes: list[dict[str, Any]] = []
    after: set[int] = set()
    for i, b in enumerate(own):
        status = "accepted" if bool(decision.accepted[i]) else "rejected"
        cluster = int(decision.labels[i])
        if status == "accepted":
            after.add(b.id)
        # The details of the decision that set the bind's current status and cluster
        # (rewritten only then: no write per bind of the space on every new bind).
        if b.status == status and b.cluster == cluster and b.id != new_bind_id:
            continue
        details: dict[str, Any] = {
            "reason": decision.reason,
            "method": config.method,
            "chosen": decision.chosen,
            "neighbours_with_accepted_binds": len(nbr),
        }
        if config.method == "contrast" and len(scores) == len(own):
            details["score"] = round(float(scores[i]), 3)
        elif decision.reason == "eq3.4" and len(scores):
            details["cluster_scores"] = [round(float(x), 3) for x in scores]
        changes.append(
            {"id": b.id, "status": status, "cluster": cluster, "filter_details": details}
        )
    _store_statuses(session, changes)
    old = after - {new_bind_id} if new_bind_id is not None else after
    flipped = old != before or (not before and bool(after))
    return Examined(space.id, after != before, bool(before), bool(after), decision, flipped)


# --------------------------------------------------------------------------- apply


@dataclass
class Outcome:
    examined: list[int] = field(default_factory=list)
    fingerprints_changed: list[str] = field(default_factory=list)
    fingerprint_version: int = 0
    coverage_floors: list[int] = field(default_factory=list)


def _rebuild(
    session: Session,
    *,
    spaces: Iterable[SpaceRow],
    version: int,
    floor_names: dict[int, str],
    increments: dict[int, BindFeatureRow] | None = None,
) -> list[SpaceRow]:
    """Rebuild fingerprints from accepted binds; ``increments[space_id]``: the only change
    is that accepted bind joining the accepted set (§2.3.2: add its counts, no re-sum)."""
    changed = []
    increments = increments or {}
    for s in spaces:
        inc = increments.get(s.id)
        cur = fps.current_fingerprint(session, space=s)
        if inc is not None and cur is not None and not cur.removed:
            counts = fps.sum_counts([cur.aps, inc.counts])
            n_scans, n_binds = cur.n_scans + inc.n_scans, cur.n_binds + 1
        else:
            counts, n_scans, n_binds = fps.accepted_counts(session, space_id=s.id)
        if fps.store_fingerprint(
            session,
            space=s,
            floor_name=floor_names[s.floor_id],
            counts=counts,
            n_scans=n_scans,
            n_binds=n_binds,
            version=version,
            row=cur,
        ):
            changed.append(s)
    return changed


def _finish(
    session: Session,
    *,
    building_id: int,
    to_rebuild: dict[int, SpaceRow],
    bound_changes: dict[int, tuple[bool, bool]],
    outcome: Outcome,
    floors: dict[int, FloorRow],
    increments: dict[int, BindFeatureRow] | None = None,
    keep: tuple[Any, ...] = (),
) -> Outcome:
    session.flush()
    for s in to_rebuild.values():
        if s.floor_id not in floors:
            floors[s.floor_id] = session.get(FloorRow, s.floor_id)
    if to_rebuild:
        version = fps.next_fingerprint_version(session, building_id=building_id)
        changed = _rebuild(
            session,
            spaces=to_rebuild.values(),
            version=version,
            floor_names={fid: f.name for fid, f in floors.items()},
            increments=increments,
        )
        for fid in {s.floor_id for s in changed}:
            fps.floor_state(session, floor=floors[fid]).fingerprint_version = version
        outcome.fingerprints_changed = sorted(s.name for s in changed)
        outcome.fingerprint_version = version
    by_floor: dict[int, tuple[list[str], list[str]]] = defaultdict(lambda: ([], []))
    for sid, (was, now) in bound_changes.items():
        if was != now:
            s = to_rebuild.get(sid) or session.get(SpaceRow, sid)
            by_floor[s.floor_id][0 if now else 1].append(s.name)
    for fid, (up, down) in by_floor.items():
        floor = floors.get(fid) or session.get(FloorRow, fid)
        if cov.update_floor(session, floor=floor, became_bound=up, became_unbound=down):
            outcome.coverage_floors.append(fid)
    return outcome


def on_bind_stored(
    session: Session, bind: BindRow, *, config: OrganicConfig | None = None
) -> Outcome:
    """The hook: filter, bounded re-examination, fingerprints, Voronoi (same transaction)."""
    config = config or CONFIG
    outcome = Outcome()
    if bind.space_id is None:
        return outcome
    space = session.get(SpaceRow, bind.space_id)
    assert space is not None
    floor = session.get(FloorRow, space.floor_id)
    assert floor is not None
    # Serialise this floor's binds (kept referenced: later look-ups hit the identity map).
    floor_state = fps.floor_state(session, floor=floor, lock=True)
    feat = fps.bind_features(session, bind=bind, new=True)
    session.flush()
    nbr_ids = cached_neighbours(session, space=space, radius=config.radius)
    first = examine_space(session, space=space, config=config, new_bind_id=bind.id, nbr_ids=nbr_ids)
    outcome.examined.append(space.id)
    to_rebuild = {space.id: space} if first.changed else {}
    increments = (
        {space.id: feat}
        if first.changed and not first.flipped and bind.status == "accepted"
        else {}
    )
    bound = {space.id: (first.bound_before, first.bound_after)}
    if first.flipped and config.enabled:
        session.flush()  # the reads below are Core (no autoflush): make statuses visible
        with_binds = set(session.connection().scalars(_Q_WITH_BINDS, {"ids": nbr_ids}))
        todo = [s for s in nbr_ids if s in with_binds][: config.max_reexamine]
        for sid in todo:
            nsp = session.get(SpaceRow, sid)
            ex = examine_space(session, space=nsp, config=config)
            outcome.examined.append(sid)
            if ex.changed:  # (never recurses: its own neighbours are not re-examined)
                to_rebuild[sid] = nsp
                bound[sid] = (ex.bound_before, ex.bound_after)
    return _finish(
        session,
        building_id=bind.building_id,
        to_rebuild=to_rebuild,
        bound_changes=bound,
        outcome=outcome,
        floors={floor.id: floor},
        increments=increments,
        keep=(floor_state,),
    )


def _lock_building(session: Session, *, building: BuildingRow) -> list[FloorRow]:
    """Whole-building work (reclassify, import): every floor's state row FOR UPDATE, in
    floor-id order (the order binds take them: floor, then the building version row)."""
    floors = list(
        session.scalars(
            select(FloorRow).where(FloorRow.building_id == building.id).order_by(FloorRow.id)
        )
    )
    for f in floors:
        fps.floor_state(session, floor=f, lock=True)
    return floors


def _rebuild_building(
    session: Session, *, building: BuildingRow, floors: list[FloorRow]
) -> Outcome:
    outcome = Outcome()
    session.flush()
    version = fps.next_fingerprint_version(session, building_id=building.id)
    spaces = list(session.scalars(select(SpaceRow).where(SpaceRow.building_id == building.id)))
    names = {f.id: f.name for f in floors}
    changed = _rebuild(session, spaces=spaces, version=version, floor_names=names)
    n_orphans = fps.tombstone_orphans(session, building_id=building.id, version=version)
    changed_floors = {s.floor_id for s in changed}
    for f in floors:
        st = fps.floor_state(session, floor=f)
        if f.id in changed_floors or n_orphans:  # removals may be on any floor
            st.fingerprint_version = version
        if cov.recompute_floor(session, floor=f, bound=cov.bound_spaces(session, f.id)):
            outcome.coverage_floors.append(f.id)
    outcome.fingerprints_changed = sorted(s.name for s in changed)
    outcome.fingerprint_version = version
    return outcome


def reclassify(
    session: Session, *, building: BuildingRow, config: OrganicConfig | None = None
) -> dict[str, Any]:
    """Re-run the filter over every space of ``building`` with binds (one pass, spaces in
    id order), then rebuild its fingerprints and coverage. Does not commit."""
    config = config or CONFIG
    floors = _lock_building(session, building=building)
    before = dict(
        session.execute(
            select(BindRow.id, BindRow.status).where(BindRow.building_id == building.id)
        ).all()
    )
    space_ids = sorted(
        set(
            session.scalars(
                select(BindRow.space_id)
                .where(BindRow.building_id == building.id, BindRow.space_id.is_not(None))
                .distinct()
            )
        )
    )
    for sid in space_ids:
        examine_space(session, space=session.get(SpaceRow, sid), config=config)
    session.flush()
    after = dict(
        session.execute(
            select(BindRow.id, BindRow.status).where(BindRow.building_id == building.id)
        ).all()
    )
    out = _rebuild_building(session, building=building, floors=floors)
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


def after_import(session: Session, building: BuildingRow) -> Outcome:
    """After a floor-plan import: fingerprints follow the re-linked binds (statuses are
    kept; binds never examined are examined), tombstones for spaces that disappeared,
    and each floor's Voronoi diagram recomputed."""
    floors = _lock_building(session, building=building)
    pending = set(
        session.scalars(
            select(BindRow.space_id).where(
                BindRow.building_id == building.id,
                BindRow.space_id.is_not(None),
                BindRow.status == "pending",
            )
        )
    )
    for sid in sorted(pending):
        examine_space(session, space=session.get(SpaceRow, sid), config=CONFIG)
    return _rebuild_building(session, building=building, floors=floors)


def register() -> None:
    """Attach the pipeline to the bind and import seams (idempotent).

    ``OIL_DERIVED_STATE=0`` leaves them detached (storage alone: for benchmarks only —
    no fingerprints, coverage or route networks are then made)."""
    from server.services import binds, buildings

    if os.environ.get("OIL_DERIVED_STATE", "1").lower() in ("0", "false", "no"):
        return

    if _hook not in binds.AFTER_BIND_STORED:
        binds.AFTER_BIND_STORED.append(_hook)
    if _import_hook not in buildings.AFTER_IMPORT:
        buildings.AFTER_IMPORT.append(_import_hook)


def _hook(session: Session, bind: BindRow) -> None:
    on_bind_stored(session, bind)


def _import_hook(session: Session, row: BuildingRow, building: Any) -> None:
    from server.services.routes import build_and_store

    build_and_store(session, row=row, building=building)
    after_import(session, row)
