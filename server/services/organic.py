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

import bisect
import os
import threading
import weakref
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any

import numpy as np
from sqlalchemy import Integer, bindparam, func, or_, select, update
from sqlalchemy.orm import Session
from sqlalchemy.orm.attributes import set_committed_value
from sqlalchemy.orm.util import identity_key

from oil.organic.bind_filter import BindFilter, Binds, Decision
from oil.organic.bind_vector import UNHEARD_DBM
from server.models import (
    BindFeatureRow,
    BindRow,
    BuildingRow,
    FloorRow,
    OrganicBuildingStateRow,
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
    ``OIL_FILTER_ENABLED`` (0 accepts every bind: fingerprints from all binds),
    ``OIL_FILTER_LOCAL_BINDS`` (contrast method: K of the density-adaptive neighbourhood,
    :class:`BindFilter` ``local_binds``, default 24; 0 or ``none``: every neighbour within
    the radius), ``OIL_FILTER_SUPPORT_FRACTION`` (contrast method: :class:`BindFilter`
    ``support_fraction``, default 0.025; 0: the nearest match alone),
    ``OIL_FILTER_MAX_SPACE_BINDS`` (the newest binds of a space the filter decides,
    default 50).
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
    #: Contrast method: *local* = the space's binds plus the nearest neighbours' accepted
    #: binds until this many (``BindFilter(local_binds=K)``; beyond the thesis); None: all.
    #: 24 by measurement (docs/organic-service.md): ingestion bench recall 0.18 → 0.94
    #: (floor errors), 0.81 → 0.97 (building errors), precision 1.00 both.
    local_binds: int | None = 24
    #: Contrast method: a bind's match is its k-th nearest, k = 1 + floor(f * n) in a space
    #: of n binds (``BindFilter(support_fraction=f)``; beyond the thesis). 0.025 by
    #: measurement (docs/organic-service.md): ingestion bench at 6,000 binds, rejection
    #: recall 0.70 -> 0.99 at precision 1.00 (0.05 the same; simulator precision lower).
    support_fraction: float = 0.025
    #: The filter decides a space's newest binds, at most this many (older ones keep their
    #: status; beyond the thesis): per-bind work stays bounded as a busy room's binds pile
    #: up (one examination of n binds is O(n^2): 2 ms at 100, 34 ms at 1,000). 50 by
    #: measurement (docs/organic-service.md): 6,000 binds on 20 rooms, 136.7 binds/s
    #: (100: 80.8; no window: 56.3) at the same rejection recall.
    max_space_binds: int = 50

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
            local_binds=_local_binds(e("OIL_FILTER_LOCAL_BINDS"), cls.local_binds),
            support_fraction=float(e("OIL_FILTER_SUPPORT_FRACTION", cls.support_fraction)),
            max_space_binds=int(e("OIL_FILTER_MAX_SPACE_BINDS", cls.max_space_binds)),
        )

    def bind_filter(self) -> BindFilter:
        return BindFilter(
            d_star=self.d_star,
            radius=self.radius,
            method=self.method,
            margin=self.margin,
            max_reexamine=self.max_reexamine,
            local_binds=self.local_binds,
            support_fraction=self.support_fraction,
        )


def _local_binds(raw: str | None, default: int | None) -> int | None:
    """``OIL_FILTER_LOCAL_BINDS``: unset → ``default``; ``0``/``none``/``off`` → None."""
    if raw is None or not raw.strip():
        return default
    if raw.strip().lower() in ("0", "none", "off", "false", "no"):
        return None
    k = int(raw)
    if k < 1:
        raise ValueError(f"OIL_FILTER_LOCAL_BINDS must be >= 1 (or 0/none: off), got {raw!r}")
    return k


CONFIG = OrganicConfig.from_env()


# --------------------------------------------------------------------------- neighbours


def neighbours(session: Session, *, space: SpaceRow, radius: float) -> list[int]:
    """Spaces on the same floor within ``radius`` of ``space``'s centroid, or linked to it
    by a horizontal portal, nearest first by centroid distance, ties by name (ids) — the
    order of :func:`oil.organic.bind_store.neighbour_graph`, which ``local_binds`` relies on."""
    rows = (
        session.connection()
        .execute(
            select(SpaceRow.id, SpaceRow.centroid_x, SpaceRow.centroid_y, SpaceRow.name).where(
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
    dist: dict[int, tuple[float, str, int]] = {}
    for sid, x, y, name in rows:
        d = float(np.hypot(x - space.centroid_x, y - space.centroid_y))
        if d <= radius:
            dist[sid] = (d, name, sid)
    missing = link_ids - set(dist)
    if missing:
        for sid, x, y, name in (
            session.connection()
            .execute(
                select(SpaceRow.id, SpaceRow.centroid_x, SpaceRow.centroid_y, SpaceRow.name).where(
                    SpaceRow.id.in_(missing)
                )
            )
            .all()
        ):
            dist[sid] = (float(np.hypot(x - space.centroid_x, y - space.centroid_y)), name, sid)
    return [s for s, _ in sorted(dist.items(), key=lambda kv: kv[1])]


#: Per-engine memos (a plan's neighbourhoods, floor ids and names): keyed by the engine
#: as well, since building and floor ids repeat across databases.
_MEMOS: weakref.WeakKeyDictionary[Any, dict[str, dict[Any, Any]]] = weakref.WeakKeyDictionary()
_MEMOS_LOCK = threading.Lock()


def _memo(session: Session, name: str) -> dict[Any, Any]:
    engine = session.get_bind()
    with _MEMOS_LOCK:
        return _MEMOS.setdefault(engine, {}).setdefault(name, {})


_NEIGHBOURS_MAX = 200_000


def cached_neighbours(session: Session, *, space: SpaceRow, radius: float) -> list[int]:
    """:func:`neighbours`, memoised per (building, plan version, space, radius): the
    neighbourhood is a function of the plan alone, and every re-import bumps the version."""
    b = session.get(BuildingRow, space.building_id)
    key = (space.building_id, b.plan_version if b else -1, space.id, float(radius))
    memo = _memo(session, "neighbours")
    hit = memo.get(key)
    if hit is None:
        if len(memo) >= _NEIGHBOURS_MAX:
            memo.clear()
        hit = memo[key] = neighbours(session, space=space, radius=radius)
    return list(hit)


# --------------------------------------------------------------------------- vectors


# Statements built once (bound parameters): no expression building per bind.
_Q_MEANS = select(BindFeatureRow.bind_id, BindFeatureRow.mean).where(
    BindFeatureRow.bind_id.in_(bindparam("ids", expanding=True))
)
#: A space's binds, newest first, at most ``w`` (:attr:`OrganicConfig.max_space_binds`).
_Q_SPACE_BINDS = (
    select(BindRow.id, BindRow.status, BindRow.cluster, BindRow.client_uuid)
    .where(BindRow.space_id == bindparam("sid"))
    .order_by(BindRow.id.desc())
    .limit(bindparam("w", type_=Integer))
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
_Q_SPACES = select(SpaceRow).where(SpaceRow.id.in_(bindparam("ids", expanding=True)))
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


_Q_ACCEPTED_BEFORE = (
    select(BindRow.id)
    .where(
        BindRow.space_id == bindparam("sid"),
        BindRow.id < bindparam("below"),
        BindRow.status == "accepted",
    )
    .limit(1)
)


def _accepted_before(session: Session, space_id: int, below: int) -> bool:
    """Whether the space has an accepted bind older than bind ``below`` (outside the
    filter's window)."""
    q = session.connection().scalar(_Q_ACCEPTED_BEFORE, {"sid": space_id, "below": below})
    return q is not None


def _own_bind(session: Session, bind_id: int, *, cached: bool) -> _OwnBind:
    """This transaction's new bind as a record (its vector only for the SQL path)."""
    b = session.get(BindRow, bind_id)
    assert b is not None
    mean = _EMPTY if cached else _means(session, [(b.id, b.client_uuid)], bind_id)[b.id]
    return _OwnBind(b.id, b.status, b.cluster, mean)


def _space_binds(
    session: Session, space_id: int, window: int, fresh: int | None = None
) -> list[_OwnBind]:
    """The ``window`` newest binds of a space, oldest first, as plain records (Core: no
    ORM objects to build and flush)."""
    rows = session.connection().execute(_Q_SPACE_BINDS, {"sid": space_id, "w": window}).all()
    rows.reverse()
    means = _means(session, [(r[0], r[3]) for r in rows], fresh)
    return [_OwnBind(bid, status, cluster, means[bid]) for bid, status, cluster, _ in rows]


_BT = BindRow.__table__
#: Status writes and stamps as prebuilt Core statements (no ORM unit of work per bind).
_Q_SET_STATUS = (
    update(_BT)
    .where(_BT.c.id == bindparam("b_id"))
    .values(
        status=bindparam("b_status"),
        cluster=bindparam("b_cluster"),
        filter_details=bindparam("b_details"),
    )
)
#: The new bind's status written with its stamp (one UPDATE instead of two; see
#: :data:`STATUS_DEFERRED`).
_Q_SET_STATUS_STAMPED = _Q_SET_STATUS.values(status_version=bindparam("b_version"))
_Q_STAMP = (
    update(_BT)
    .where(_BT.c.id.in_(bindparam("ids", expanding=True)))
    .values(status_version=bindparam("v"))
)


def _store_statuses(
    session: Session, changes: list[dict[str, Any]], space_id: int, *, defer: bool = False
) -> None:
    """Write status/cluster/details with one executemany UPDATE by primary key (visible
    to this transaction's reads at once); ORM objects in the session (the new bind) get
    the values as committed state (no second UPDATE at flush). Each write is remembered
    (:data:`STATUS_CHANGES`) for the status-version stamp. ``defer``: held back until
    :func:`_write_deferred` (only for rows no other transaction can see)."""
    rows = []
    log = session.info.setdefault(STATUS_CHANGES, {})
    for ch in changes:
        log[ch["id"]] = (space_id, ch["status"])
        obj = session.identity_map.get(identity_key(BindRow, ch["id"]))
        if obj is not None:
            set_committed_value(obj, "status", ch["status"])
            set_committed_value(obj, "cluster", ch["cluster"])
            set_committed_value(obj, "filter_details", ch["filter_details"])
        rows.append(
            {
                "b_id": ch["id"],
                "b_status": ch["status"],
                "b_cluster": ch["cluster"],
                "b_details": ch["filter_details"],
            }
        )
    if rows and defer:
        session.info.setdefault(STATUS_DEFERRED, []).extend(rows)
    elif rows:
        session.connection().execute(_Q_SET_STATUS, rows)


def _write_deferred(session: Session, version: int | None = None) -> set[int]:
    """Write the held-back status rows, stamped with ``version`` if given; their ids."""
    rows = session.info.pop(STATUS_DEFERRED, None)
    if not rows:
        return set()
    if version is None:
        session.connection().execute(_Q_SET_STATUS, rows)
    else:
        session.connection().execute(
            _Q_SET_STATUS_STAMPED, [{**r, "b_version": version} for r in rows]
        )
    return {r["b_id"] for r in rows}


def _accepted_means(
    session: Session, space_ids: list[int], per_space: int
) -> dict[int, list[tuple[int, Vec]]]:
    """The most recent ``per_space`` accepted binds of each space, with their vectors, in
    the order of ``space_ids`` (nearest first: ``local_binds`` takes neighbours in order,
    as the cache path does), spaces without accepted binds left out."""
    if not space_ids:
        return {}
    rows = session.connection().execute(_Q_ACCEPTED, {"ids": list(space_ids)}).all()
    picked: dict[int, list[tuple[int, Any]]] = defaultdict(list)
    for sid, bid, u in rows:
        if len(picked[sid]) < per_space:
            picked[sid].append((bid, u))
    order = [sid for sid in dict.fromkeys(space_ids) if sid in picked]
    means = _means(session, [r for sid in order for r in picked[sid]])
    return {sid: [(bid, means[bid]) for bid, _ in picked[sid]] for sid in order}


_Q_FLOOR_NAMES = select(FloorRow.id, FloorRow.name).where(FloorRow.building_id == bindparam("bid"))


def _per_plan(session: Session, building_id: int, name: str, load: Callable[[], Any]) -> Any:
    """``load()`` memoised per (building, plan version): every re-import bumps the version."""
    b = session.get(BuildingRow, building_id)
    key = (building_id, b.plan_version if b else -1)
    memo = _memo(session, name)
    hit = memo.get(key)
    if hit is None:
        if len(memo) > 10_000:
            memo.clear()
        hit = memo[key] = load()
    return hit


def _floor_names(session: Session, building_id: int) -> dict[int, str]:
    """``{floor id: name}`` of a building, memoised per plan version."""
    return _per_plan(
        session,
        building_id,
        "floor_names",
        lambda: dict(session.connection().execute(_Q_FLOOR_NAMES, {"bid": building_id}).all()),
    )


def _building_floors(session: Session, building_id: int) -> list[int]:
    """Floor ids of a building, memoised per plan version."""
    return _per_plan(
        session,
        building_id,
        "floors",
        lambda: list(session.connection().scalars(_Q_FLOORS, {"bid": building_id})),
    )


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


# --------------------------------------------------------------------------- cache

#: ``session.info`` keys: ``{bind id: (space id, status)}`` of this transaction's status
#: writes (stamped with the building version, migration 0003), and the cache update to
#: apply once the bind has committed.
STATUS_CHANGES = "oil_status_changes"
#: ``session.info`` key: status rows of the new bind not yet written. Its first
#: examination usually changes only its own row, which no other transaction can see (nor
#: lock), so it is written once, with its stamp, after the version is taken.
STATUS_DEFERRED = "oil_status_deferred"
CACHE_PENDING = "oil_cache_pending"
#: ``session.info`` key: ``(cache, bind id)`` while the cache holds that bind's
#: uncommitted row (dropped after the commit, or the rollback).
CACHE_FRESH = "oil_cache_fresh"


class AcceptedCache:
    """A building's accepted binds as of building fingerprint version ``version``: their
    vectors as rows of one dense matrix over the building's APs (§3.2.1: -100 dBm where
    unheard), per space (most recent first) and per floor, so the filter's neighbour and
    context binds are array slices instead of queries and JSON decoding on every bind.

    Per process (and engine); every use is validated in the bind's transaction, after the
    floor lock, against ``organic_building_state.fingerprint_version`` (the version moves
    in every transaction that changes any accepted set) and the building's plan version;
    when behind, the binds whose ``status_version`` is newer are fetched (one indexed
    query) and applied. A bind's own transaction applies its changes after commit only if
    the cache is at the version just before its own (no other commit in between).
    Read the version first, then rows: a row newer than the version read only makes the
    next check fetch it again (applying is idempotent), never misses one.
    """

    def __init__(self, building_id: int, plan_version: int, floor_of: dict[int, int]) -> None:
        self.lock = threading.Lock()
        self.building_id = building_id
        self.plan_version = plan_version
        self.version = -1
        self.floor_of = floor_of  # space id -> floor id
        self.col: dict[str, int] = {}
        self.mat = np.full((256, 16), UNHEARD_DBM)
        self.sq = np.zeros(256)  # signal_stats of each row (Eq. 3.2's norms, heard counts)
        self.nh = np.zeros(256)
        self.n = 0
        self.row_of: dict[int, int] = {}  # bind id -> row (any bind whose vector we hold)
        self.fresh_rows: dict[int, int] = {}  # uncommitted binds' rows (add_fresh)
        self.fresh_means: dict[int, dict[str, float] | None] = {}  # ... and their vectors
        self.space_of: dict[int, int] = {}  # accepted bind -> space
        self.by_space: dict[int, list[int]] = defaultdict(list)  # accepted, id descending
        self._floor: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    # rows ------------------------------------------------------------------------
    def _cols(self, mean: dict[str, float]) -> np.ndarray:
        col = self.col
        cols = np.fromiter((col.setdefault(a, len(col)) for a in mean), np.int64, len(mean))
        if len(col) > self.mat.shape[1]:
            grown = np.full((self.mat.shape[0], max(2 * self.mat.shape[1], len(col))), UNHEARD_DBM)
            grown[:, : self.mat.shape[1]] = self.mat
            self.mat = grown
        return cols

    def _new_row(self, mean: dict[str, float] | None) -> int:
        if self.n == self.mat.shape[0]:
            cap = 2 * self.n
            grown = np.full((cap, self.mat.shape[1]), UNHEARD_DBM)
            grown[: self.n] = self.mat
            self.mat = grown
            self.sq = np.concatenate([self.sq, np.zeros(cap - self.n)])
            self.nh = np.concatenate([self.nh, np.zeros(cap - self.n)])
        r = self.n
        if mean:
            cols = self._cols(mean)
            vals = np.fromiter(mean.values(), float, len(mean))
            self.mat[r, cols] = vals
            shifted = np.maximum(self.mat[r] - UNHEARD_DBM, 0.0)
            self.sq[r], self.nh[r] = float(shifted @ shifted), float((shifted > 0).sum())
        self.n += 1
        return r

    def add_row(self, bid: int, mean: dict[str, float] | None) -> int:
        """The row of a committed bind (vectors never change: added once)."""
        r = self.row_of.get(bid)
        if r is None:
            r = self.row_of[bid] = self._new_row(mean)
        return r

    def add_fresh(self, bid: int, mean: dict[str, float] | None) -> int:
        """A row for the bind of an uncommitted transaction: kept apart (``fresh_rows``)
        until it commits, so an id that SQLite hands out again after a rollback never
        maps to it."""
        r = self.fresh_rows[bid] = self._new_row(mean)
        self.fresh_means[bid] = mean
        return r

    def pop_fresh(self, bid: int) -> int | None:
        """Forget an uncommitted bind's row (its transaction ended); the row, if held."""
        self.fresh_means.pop(bid, None)
        return self.fresh_rows.pop(bid, None)

    def adopt_fresh(self, old: AcceptedCache) -> None:
        """Carry the uncommitted binds' rows of ``old`` over into this (reloaded) cache:
        transactions still in flight hold their ids and look their rows up again."""
        for bid, mean in old.fresh_means.items():
            self.add_fresh(bid, mean)

    def set_status(self, bid: int, space_id: int | None, accepted: bool) -> None:
        """Apply a bind's current status (idempotent); its row must be held if accepted."""
        old = self.space_of.pop(bid, None)
        if old is not None:
            self.by_space[old].remove(bid)
            self._floor.pop(self.floor_of.get(old, -1), None)
        if accepted and space_id is not None and space_id in self.floor_of:
            lst = self.by_space[space_id]
            if not lst or lst[-1] > bid:
                lst.append(bid)
            else:
                bisect.insort(lst, bid, key=lambda b: -b)  # most recent (highest id) first
            self.space_of[bid] = space_id
            fid = self.floor_of[space_id]
            hit = self._floor.get(fid)
            if hit is not None and (not len(hit[0]) or bid > hit[0][0]):
                # The usual case, a new bind (the highest id): put it first, no re-sort.
                ids, sps, rows = hit
                self._floor[fid] = (
                    np.concatenate(([bid], ids)),
                    np.concatenate(([space_id], sps)),
                    np.concatenate(([self.row_of[bid]], rows)),
                )
            else:
                self._floor.pop(fid, None)

    # reads (under ``lock``) ----------------------------------------------------------
    # ``ov``: this transaction's status writes by space, ``{space: {bind: status}}``, over
    # the committed state; ``extra``: rows of binds not in ``row_of`` (its new bind).
    def _accepted(self, sid: int, ov: dict[int, dict[int, str]] | None) -> list[int]:
        base = self.by_space.get(sid) or []
        ch = ov.get(sid) if ov else None
        if not ch:
            return base
        keep = [b for b in base if ch.get(b, "accepted") == "accepted"]
        have = set(keep)
        keep += [b for b, st in ch.items() if st == "accepted" and b not in have]
        keep.sort(reverse=True)
        return keep

    def _row(self, bid: int, extra: dict[int, int] | None) -> int:
        r = self.row_of.get(bid)
        return r if r is not None or extra is None else extra[bid]

    def neighbour_rows(
        self,
        space_ids: list[int],
        per_space: int,
        ov: dict[int, dict[int, str]] | None = None,
        extra: dict[int, int] | None = None,
    ) -> dict[int, list[int]]:
        out = {}
        for sid in space_ids:
            ids = self._accepted(sid, ov)
            if ids:
                out[sid] = [self._row(b, extra) for b in ids[:per_space]]
        return out

    def _floor_arrays(
        self,
        fid: int,
        ov: dict[int, dict[int, str]] | None = None,
        extra: dict[int, int] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        hit = None if ov else self._floor.get(fid)
        if hit is None:
            spaces = set(self.by_space) | set(ov or ())
            pairs = [
                (b, sid)
                for sid in spaces
                if self.floor_of.get(sid) == fid
                for b in self._accepted(sid, ov)
            ]
            pairs.sort(reverse=True)
            ids = np.fromiter((p[0] for p in pairs), np.int64, len(pairs))
            sps = np.fromiter((p[1] for p in pairs), np.int64, len(pairs))
            rows = np.fromiter((self._row(p[0], extra) for p in pairs), np.int64, len(pairs))
            hit = (ids, sps, rows)
            if not ov:
                self._floor[fid] = hit
        return hit

    def context_rows(
        self,
        exclude: int,
        per_floor: int,
        ov: dict[int, dict[int, str]] | None = None,
        extra: dict[int, int] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The ``per_floor`` most recent accepted binds of every floor outside ``exclude``
        (as ``_Q_CONTEXT`` per floor, floors in id order): (bind ids, rows)."""
        touched = {self.floor_of.get(sid) for sid in ov} if ov else set()
        ids, rows = [], []
        for fid in sorted(set(self.floor_of.values())):
            if fid in touched:
                fi, fs, fr = self._floor_arrays(fid, ov, extra)
            else:
                fi, fs, fr = self._floor_arrays(fid)
            keep = fs != exclude
            ids.append(fi[keep][:per_floor])
            rows.append(fr[keep][:per_floor])
        if not ids:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        return np.concatenate(ids), np.concatenate(rows)


_CACHES: weakref.WeakKeyDictionary[Any, dict[int, AcceptedCache]] = weakref.WeakKeyDictionary()
_CACHES_LOCK = threading.Lock()
_CACHE_ENABLED = os.environ.get("OIL_FILTER_CACHE", "1").lower() not in ("0", "false", "no")
#: A building with more accepted binds than this is filtered from SQL (no cache).
CACHE_MAX_BINDS = int(os.environ.get("OIL_FILTER_CACHE_MAX_BINDS", "200000"))

_Q_VERSION = select(OrganicBuildingStateRow.fingerprint_version).where(
    OrganicBuildingStateRow.building_id == bindparam("bid")
)
_Q_CACHE_SPACES = select(SpaceRow.id, SpaceRow.floor_id).where(
    SpaceRow.building_id == bindparam("bid")
)
_Q_CACHE_FULL = (
    select(BindRow.id, BindRow.space_id, BindRow.status, BindFeatureRow.mean)
    .outerjoin(BindFeatureRow, BindFeatureRow.bind_id == BindRow.id)
    .where(
        BindRow.building_id == bindparam("bid"),
        BindRow.status == "accepted",
        BindRow.space_id.is_not(None),
    )
)
_Q_CACHE_COUNT = select(func.count()).where(
    BindRow.building_id == bindparam("bid"), BindRow.status == "accepted"
)
_Q_CACHE_DELTA = (
    select(BindRow.id, BindRow.space_id, BindRow.status, BindFeatureRow.mean)
    .outerjoin(BindFeatureRow, BindFeatureRow.bind_id == BindRow.id)
    .where(BindRow.building_id == bindparam("bid"), BindRow.status_version > bindparam("v"))
)
_Q_OWN = (  # (newest first, at most ``w``, as _Q_SPACE_BINDS)
    select(BindRow.id, BindRow.status, BindRow.cluster)
    .where(BindRow.space_id == bindparam("sid"))
    .order_by(BindRow.id.desc())
    .limit(bindparam("w", type_=Integer))
)


def _apply_rows(session: Session, cache: AcceptedCache, rows: Iterable[Any]) -> None:
    for bid, sid, status, mean in rows:
        if status == "accepted":
            if mean is None:  # a bind stored before features existed
                mean = fps.bind_features(session, bind=session.get(BindRow, bid)).mean
            cache.add_row(bid, mean)
        cache.set_status(bid, sid, status == "accepted")


def building_cache(session: Session, building: BuildingRow) -> AcceptedCache | None:
    """The validated accepted-bind cache of ``building``, its ``lock`` held (release it!);
    None: caching is off or the building is too large (filter from SQL)."""
    if not _CACHE_ENABLED:
        return None
    engine = session.get_bind()
    conn = session.connection()
    version = conn.scalar(_Q_VERSION, {"bid": building.id})
    if version is None:
        return None
    with _CACHES_LOCK:
        per = _CACHES.setdefault(engine, {})
        cache = per.get(building.id)
        if cache is None or cache.plan_version != building.plan_version:
            floor_of = dict(conn.execute(_Q_CACHE_SPACES, {"bid": building.id}).all())
            cache = per[building.id] = AcceptedCache(building.id, building.plan_version, floor_of)
    cache.lock.acquire()
    try:
        if cache.version > version:
            # Another floor's bind committed between our version read and the cache lock
            # (PostgreSQL, READ COMMITTED): its commit is visible now, read again.
            version = conn.scalar(_Q_VERSION, {"bid": building.id})
        if cache.n > CACHE_MAX_BINDS:  # grown past the bound: reload (or give up) below
            cache.version = -1
        if cache.version == version:
            return cache
        if cache.version < 0 or cache.version > version:
            fresh = AcceptedCache(building.id, building.plan_version, cache.floor_of)
            if (conn.scalar(_Q_CACHE_COUNT, {"bid": building.id}) or 0) > CACHE_MAX_BINDS:
                # Too large to hold: filter from SQL; keep only an empty, invalid cache.
                cache.__dict__.update({k: v for k, v in fresh.__dict__.items() if k != "lock"})
                cache.lock.release()
                return None
            _apply_rows(session, fresh, conn.execute(_Q_CACHE_FULL, {"bid": building.id}))
            fresh.adopt_fresh(cache)
            cache.__dict__.update({k: v for k, v in fresh.__dict__.items() if k != "lock"})
        else:
            _apply_rows(
                session,
                cache,
                conn.execute(_Q_CACHE_DELTA, {"bid": building.id, "v": cache.version}),
            )
        cache.version = version
        return cache
    except BaseException:
        cache.version = -1  # half applied: reload next time
        cache.lock.release()
        raise


def on_bind_committed(session: Session) -> None:
    """After the bind's commit: its accepted-set changes go into the cache, if the cache is
    at the version just before this transaction's (else the next bind fetches them)."""
    session.info.pop(CACHE_FRESH, None)
    pending = session.info.pop(CACHE_PENDING, None)
    if pending is None:
        return
    cache, version, changes, fresh = pending
    with cache.lock:
        rows = {bid: r for bid in fresh if (r := cache.pop_fresh(bid)) is not None}
        if cache.version != version - 1:
            return
        if any(
            status == "accepted" and bid not in cache.row_of and bid not in rows
            for bid, (_, status) in changes.items()
        ):
            return  # a vector we do not hold: the next bind's delta fetch brings it
        for bid, (sid, status) in changes.items():
            if status == "accepted" and bid not in cache.row_of:
                cache.row_of[bid] = rows[bid]
            cache.set_status(bid, sid, status == "accepted")
        cache.version = version


def on_bind_rolled_back(session: Session) -> None:
    """The bind's transaction rolled back: its uncommitted row is nobody's."""
    session.info.pop(CACHE_PENDING, None)
    held = session.info.pop(CACHE_FRESH, None)
    if held is not None:
        cache, bid = held
        with cache.lock:
            cache.pop_fresh(bid)


def _stamp(
    session: Session, version: int, stamped: set[int] | None = None
) -> dict[int, tuple[int | None, str]]:
    """Stamp this transaction's status writes with the building version (0003);
    ``stamped``: rows already written with it."""
    ch: dict[int, tuple[int | None, str]] = session.info.pop(STATUS_CHANGES, None) or {}
    for bid in ch:
        obj = session.identity_map.get(identity_key(BindRow, bid))
        if obj is not None:
            set_committed_value(obj, "status_version", version)
    ids = [bid for bid in ch if not stamped or bid not in stamped]
    for k in range(0, len(ids), 500):
        session.connection().execute(_Q_STAMP, {"ids": ids[k : k + 500], "v": version})
    return ch


def _cached_groups(
    session: Session,
    cache: AcceptedCache,
    *,
    space: SpaceRow,
    own: list[tuple[int, str, int | None]],
    new_bind_id: int | None,
    fresh_mean: dict[str, float] | None,
    nbr_ids: list[int],
    config: OrganicConfig,
    overlay: dict[int, tuple[int | None, str]] | None = None,
    extra: dict[int, int] | None = None,
) -> tuple[Binds, dict[str, Binds], Binds | None]:
    """The filter's inputs from the cache (its lock held): the space's binds, the
    neighbours' accepted binds and the building context, over the columns heard by the
    space's and neighbours' binds (the context's Eq. 3.2 norms are of its full rows).
    ``overlay``: this transaction's status writes (re-examination sees them, as SQL
    would); ``extra``: rows of its uncommitted binds."""
    ov: dict[int, dict[int, str]] = defaultdict(dict)
    for bid, (sid, st_) in (overlay or {}).items():
        if sid is not None:
            ov[sid][bid] = st_
    extra = dict(extra or {})
    if new_bind_id is not None:
        extra[new_bind_id] = cache.add_fresh(new_bind_id, fresh_mean)
    missing = [b for b, _, _ in own if b not in extra and b not in cache.row_of]
    if missing:
        got = dict(session.connection().execute(_Q_MEANS, {"ids": missing}).all())
        for bid in missing:
            m = got.get(bid)
            if m is None:
                m = fps.bind_features(session, bind=session.get(BindRow, bid)).mean
            cache.add_row(bid, m)
    nb = cache.neighbour_rows(nbr_ids, config.max_neighbour_binds, ov, extra)
    own_rows = [cache._row(b, extra) for b, _, _ in own]
    local = np.asarray(own_rows + [r for v in nb.values() for r in v], dtype=np.int64)
    x = cache.mat[local]
    cols = np.flatnonzero((x > UNHEARD_DBM).any(axis=0))
    x = x[:, cols]
    n_own = len(own)
    binds = Binds(tuple(b for b, _, _ in own), x[:n_own])
    nbr: dict[str, Binds] = {}
    at = n_own
    for sid, rows in nb.items():
        nbr[str(sid)] = Binds(tuple(range(len(rows))), x[at : at + len(rows)])
        at += len(rows)
    context = None
    if config.method == "contrast":
        cids, crows = cache.context_rows(space.id, config.context_per_floor, ov, extra)
        context = Binds(
            tuple(cids.tolist()),
            cache.mat[np.ix_(crows, cols)],
            stats=(cache.sq[crows], cache.nh[crows]),
        )
    return binds, nbr, context


# --------------------------------------------------------------------------- examine


@dataclass
class Examined:
    space_id: int
    changed: bool  #: the accepted set differs from before (a new bind counts as not accepted)
    bound_before: bool
    bound_after: bool
    decision: Decision | None = None
    flipped: bool = False  #: an earlier bind changed status, or the space became bound


def _sql_groups(
    session: Session,
    *,
    space: SpaceRow,
    own: list[_OwnBind],
    nbr_ids: list[int],
    config: OrganicConfig,
) -> tuple[Binds, dict[str, Binds], Binds | None]:
    """The filter's inputs read from SQL (what the transaction sees, its writes included)."""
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
    nbr = {str(sid): parts[1 + k] for k, sid in enumerate(nb_rows)}
    return parts[0], nbr, (parts[-1] if ctx_rows is not None else None)


def examine_space(
    session: Session,
    *,
    space: SpaceRow,
    config: OrganicConfig,
    new_bind_id: int | None = None,
    nbr_ids: list[int] | None = None,
    cache: AcceptedCache | None = None,
    fresh_mean: dict[str, float] | None = None,
    extra: dict[int, int] | None = None,
    defer_new: bool = False,
) -> Examined:
    """Run the filter over the newest ``config.max_space_binds`` binds of ``space`` (the
    new bind among them), store statuses and clusters; older binds keep theirs.

    ``cache`` (validated, lock held; the space's and its neighbours' accepted sets as
    committed): neighbour and context binds come from it; ``fresh_mean`` is the new bind's
    vector. Without it everything is read from SQL (this transaction's writes included).
    ``defer_new``: if only the new bind's row changes, hold its write back
    (:data:`STATUS_DEFERRED`)."""
    if cache is not None and config.enabled:
        rows = (
            session.connection()
            .execute(_Q_OWN, {"sid": space.id, "w": config.max_space_binds})
            .all()
        )
        own = [_OwnBind(bid, status, cluster, _EMPTY) for bid, status, cluster in reversed(rows)]
    else:
        own = _space_binds(session, space.id, config.max_space_binds, new_bind_id)
    # The window: older binds keep their status, but still make the space bound (asked
    # only when the window alone would call the space unbound).
    full, oldest = len(own) >= config.max_space_binds, min((b.id for b in own), default=0)

    def older() -> bool:
        return full and _accepted_before(session, space.id, oldest)

    if new_bind_id is not None and all(b.id != new_bind_id for b in own):
        # A window's worth of binds committed after ours was inserted (rare): it is
        # decided all the same.
        own.append(_own_bind(session, new_bind_id, cached=cache is not None and config.enabled))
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
            space.id,
        )
        after = {b.id for b in own}
        bound = bool(before) or older()
        return Examined(space.id, after != before, bound, True, None, not bound)
    if nbr_ids is None:
        nbr_ids = cached_neighbours(session, space=space, radius=config.radius)
    if cache is not None:
        binds, nbr, context = _cached_groups(
            session,
            cache,
            space=space,
            own=[(b.id, b.status, b.cluster) for b in own],
            new_bind_id=new_bind_id,
            fresh_mean=fresh_mean,
            nbr_ids=nbr_ids,
            config=config,
            overlay=session.info.get(STATUS_CHANGES),
            extra=extra,
        )
    else:
        binds, nbr, context = _sql_groups(
            session, space=space, own=own, nbr_ids=nbr_ids, config=config
        )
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
    defer = defer_new and all(ch["id"] == new_bind_id for ch in changes)
    _store_statuses(session, changes, space.id, defer=defer)
    old = after - {new_bind_id} if new_bind_id is not None else after
    bound_before = bool(before) or older()
    bound_after = bool(after) or (bound_before if not before else older())
    flipped = old != before or (not bound_before and bool(after))
    return Examined(space.id, after != before, bound_before, bound_after, decision, flipped)


# --------------------------------------------------------------------------- apply


@dataclass
class Outcome:
    examined: list[int] = field(default_factory=list)
    fingerprints_changed: list[str] = field(default_factory=list)
    fingerprint_version: int = 0
    coverage_floors: list[int] = field(default_factory=list)
    #: ``{bind id: (space id, status)}`` written and stamped with ``fingerprint_version``
    status_changes: dict[int, tuple[int | None, str]] = field(default_factory=dict)


def _rebuild(
    session: Session,
    *,
    spaces: Iterable[SpaceRow],
    version: int,
    floor_names: dict[int, str],
    increments: dict[int, fps.Features] | None = None,
) -> list[SpaceRow]:
    """Rebuild fingerprints from accepted binds; ``increments[space_id]``: the only change
    is that accepted bind joining the accepted set (§2.3.2: add its counts, no re-sum)."""
    changed = []
    increments = increments or {}
    for s in spaces:
        inc = increments.get(s.id)
        if inc is not None and fps.add_to_fingerprint(
            session,
            space=s,
            floor_name=floor_names[s.floor_id],
            counts=inc.counts,
            n_scans=inc.n_scans,
            version=version,
        ):
            changed.append(s)
            continue
        cur = fps.current_fingerprint(session, space=s)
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
    increments: dict[int, fps.Features] | None = None,
) -> Outcome:
    if to_rebuild:
        # Lock order: floor rows (taken before), then the building's version row.
        with session.no_autoflush:
            version = fps.next_fingerprint_version(session, building_id=building_id)
            stamped = _write_deferred(session, version)
            outcome.status_changes = _stamp(session, version, stamped)
        session.flush()
        changed = _rebuild(
            session,
            spaces=to_rebuild.values(),
            version=version,
            floor_names=_floor_names(session, building_id),
            increments=increments,
        )
        for fid in {s.floor_id for s in changed}:
            fps.set_floor_fingerprint_version(session, floor_id=fid, version=version)
        outcome.fingerprints_changed = sorted(s.name for s in changed)
        outcome.fingerprint_version = version
    else:
        _write_deferred(session)  # no accepted set changed: written without a stamp
    by_floor: dict[int, tuple[list[str], list[str]]] = defaultdict(lambda: ([], []))
    for sid, (was, now) in bound_changes.items():
        if was != now:
            s = to_rebuild.get(sid) or session.get(SpaceRow, sid)
            by_floor[s.floor_id][0 if now else 1].append(s.name)
    for fid, (up, down) in by_floor.items():
        floor = session.get(FloorRow, fid)
        if cov.update_floor(session, floor=floor, became_bound=up, became_unbound=down):
            outcome.coverage_floors.append(fid)
    session.info.pop(STATUS_CHANGES, None)  # no accepted set changed: nothing to stamp
    return outcome


def on_bind_stored(
    session: Session, bind: BindRow, *, config: OrganicConfig | None = None
) -> Outcome:
    """The hook: filter, bounded re-examination, fingerprints, Voronoi (same transaction)."""
    config = config or CONFIG
    outcome = Outcome()
    session.info.pop(STATUS_CHANGES, None)
    session.info.pop(STATUS_DEFERRED, None)
    session.info.pop(CACHE_PENDING, None)
    if bind.space_id is None:
        return outcome
    space = session.get(SpaceRow, bind.space_id)
    assert space is not None
    # Serialise this floor's binds (the state row itself is loaded only if coverage
    # changes).
    fps.lock_floor_state(session, floor_id=space.floor_id)
    feat = fps.new_bind_features(session, bind_id=bind.id)
    nbr_ids = cached_neighbours(session, space=space, radius=config.radius)
    # Validated after the floor lock: the space's and its neighbours' accepted sets are
    # as committed by the binds before us. (The version is read by a statement of its
    # own: read inside the FOR UPDATE statement it would come from that statement's
    # snapshot, taken before the lock wait, under READ COMMITTED.)
    building = session.get(BuildingRow, space.building_id)
    cache = building_cache(session, building) if building is not None else None
    if cache is not None:
        session.info[CACHE_FRESH] = (cache, bind.id)
    try:
        first = examine_space(
            session,
            space=space,
            config=config,
            new_bind_id=bind.id,
            nbr_ids=nbr_ids,
            cache=cache,
            fresh_mean=feat.mean,
            defer_new=True,
        )
    finally:
        if cache is not None:
            cache.lock.release()
    outcome.examined.append(space.id)
    to_rebuild = {space.id: space} if first.changed else {}
    increments = (
        {space.id: feat}
        if first.changed and not first.flipped and bind.status == "accepted"
        else {}
    )
    bound = {space.id: (first.bound_before, first.bound_after)}
    if first.flipped and config.enabled:
        _write_deferred(session)
        session.flush()  # the reads below see this transaction's statuses
        with_binds = set(session.connection().scalars(_Q_WITH_BINDS, {"ids": nbr_ids}))
        todo = [s for s in nbr_ids if s in with_binds][: config.max_reexamine]
        if cache is not None:
            cache.lock.acquire()
        try:
            # From the cache with this transaction's status writes over it, or from SQL.
            use = cache if cache is not None and cache.version >= 0 else None
            extra = {bind.id: cache.fresh_rows[bind.id]} if use is not None else None
            # The neighbours' rows in one SELECT (not a look-up each).
            loaded = {sp.id: sp for sp in session.scalars(_Q_SPACES, {"ids": todo})} if todo else {}
            for sid in todo:
                nsp = loaded[sid]
                ex = examine_space(session, space=nsp, config=config, cache=use, extra=extra)
                outcome.examined.append(sid)
                if ex.changed:  # (never recurses: its own neighbours are not re-examined)
                    to_rebuild[sid] = nsp
                    bound[sid] = (ex.bound_before, ex.bound_after)
        finally:
            if cache is not None:
                cache.lock.release()
    _finish(
        session,
        building_id=bind.building_id,
        to_rebuild=to_rebuild,
        bound_changes=bound,
        outcome=outcome,
        increments=increments,
    )
    if cache is not None and outcome.status_changes:
        session.info[CACHE_PENDING] = (
            cache,
            outcome.fingerprint_version,
            outcome.status_changes,
            [bind.id],
        )
    elif cache is not None:
        with cache.lock:
            cache.pop_fresh(bind.id)
        session.info.pop(CACHE_FRESH, None)
    return outcome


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
    _stamp(session, version)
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
    """Re-run the filter over every space of ``building`` with binds (each space's newest
    ``max_space_binds``, as on a new bind; one pass, spaces in id order), then rebuild its
    fingerprints and coverage. Does not commit."""
    config = config or CONFIG
    session.info.pop(STATUS_CHANGES, None)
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
    session.info.pop(STATUS_CHANGES, None)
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
    if on_bind_committed not in binds.AFTER_BIND_COMMITTED:
        binds.AFTER_BIND_COMMITTED.append(on_bind_committed)
    if on_bind_rolled_back not in binds.AFTER_BIND_ROLLED_BACK:
        binds.AFTER_BIND_ROLLED_BACK.append(on_bind_rolled_back)
    from server.services.routes import prepare_import

    if prepare_import not in buildings.BEFORE_IMPORT:
        buildings.BEFORE_IMPORT.append(prepare_import)
    if _import_hook not in buildings.AFTER_IMPORT:
        buildings.AFTER_IMPORT.append(_import_hook)


def _hook(session: Session, bind: BindRow) -> None:
    on_bind_stored(session, bind)


def _import_hook(session: Session, row: BuildingRow, building: Any) -> None:
    after_import(session, row)  # (the route network: prepared before, see register)
