"""The accepted-bind cache: a building's accepted binds as rows of one dense matrix.

:class:`AcceptedCache` holds a building's accepted binds as of building fingerprint
version ``version``: their vectors as rows of an :class:`oil.organic.bind_matrix.BindMatrix`
(§3.2.1: -100 dBm where unheard), per space (most recent first) and per floor, so the
filter's neighbour and context binds are array slices instead of queries and JSON
decoding on every bind.

Per pipeline (one per app, hence per database); every use is validated in the bind's
transaction, after the floor lock, against ``organic_building_state.fingerprint_version``
(the version moves in every transaction that changes any accepted set) and the building's
plan version; when behind, the binds whose ``status_version`` is newer are fetched (one
indexed query) and applied. A bind's own transaction applies its changes after commit only
if the cache is at the version just before its own (no other commit in between). Read the
version first, then rows: a row newer than the version read only makes the next check
fetch it again (applying is idempotent), never misses one. The lock is held only inside
:meth:`CacheRegistry.validated` and :meth:`AcceptedCache.locked`.
"""

from __future__ import annotations

import bisect
import threading
from collections import defaultdict
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from oil.organic.bind_matrix import BindMatrix
from server.models import BindRow, BuildingRow
from server.organic import queries as q
from server.services.bind_features import bind_features

#: ``{space: {bind: status}}``: a transaction's status writes over the committed state.
Overlay = dict[int, dict[int, str]]
FloorArrays = tuple[np.ndarray, np.ndarray, np.ndarray]  # bind ids, spaces, rows


class AcceptedCache:
    """A building's accepted binds (see the module docstring); read under :meth:`locked`."""

    def __init__(self, building_id: int, plan_version: int, floor_of: dict[int, int]) -> None:
        self.lock = threading.Lock()
        self.building_id = building_id
        self.plan_version = plan_version
        self.floor_of = floor_of  # space id -> floor id
        self._reset()

    def _reset(self) -> None:
        self.version = -1
        self.m = BindMatrix()
        self.row_of: dict[int, int] = {}  # bind id -> row (any bind whose vector we hold)
        self.fresh_rows: dict[int, int] = {}  # uncommitted binds' rows (add_fresh)
        self.fresh_means: dict[int, dict[str, float] | None] = {}  # ... and their vectors
        self.space_of: dict[int, int] = {}  # accepted bind -> space
        self.by_space: dict[int, list[int]] = defaultdict(list)  # accepted, id descending
        self._floor: dict[int, FloorArrays] = {}

    @contextmanager
    def locked(self) -> Iterator[AcceptedCache]:
        with self.lock:
            yield self

    # rows ------------------------------------------------------------------------
    def add_row(self, bid: int, mean: dict[str, float] | None) -> int:
        """The row of a committed bind (vectors never change: added once)."""
        r = self.row_of.get(bid)
        if r is None:
            r = self.row_of[bid] = self.m.add(mean)
        return r

    def add_fresh(self, bid: int, mean: dict[str, float] | None) -> int:
        """A row for the bind of an uncommitted transaction: kept apart (``fresh_rows``)
        until it commits, so an id that SQLite hands out again after a rollback never
        maps to it."""
        r = self.fresh_rows[bid] = self.m.add(mean)
        self.fresh_means[bid] = mean
        return r

    def pop_fresh(self, bid: int) -> int | None:
        """Forget an uncommitted bind's row (its transaction ended); the row, if held."""
        self.fresh_means.pop(bid, None)
        return self.fresh_rows.pop(bid, None)

    def reload(self, session: Session, rows: Iterable[Any]) -> None:
        """Start over from ``rows`` (every accepted bind of the building), carrying the
        uncommitted binds' rows over: transactions in flight look their rows up again."""
        fresh = dict(self.fresh_means)
        self._reset()
        self.apply(session, rows)
        for bid, mean in fresh.items():
            self.add_fresh(bid, mean)

    def apply(self, session: Session, rows: Iterable[Any]) -> None:
        """Apply ``(bind id, space id, status, mean)`` rows (idempotent)."""
        for bid, sid, status, mean in rows:
            if status == "accepted":
                if mean is None:  # a bind stored before features existed
                    b = session.get(BindRow, bid)
                    assert b is not None
                    mean = bind_features(session, bind=b).mean
                self.add_row(bid, mean)
            self.set_status(bid, sid, status == "accepted")

    def set_status(self, bid: int, space_id: int | None, accepted: bool) -> None:
        """Apply a bind's current status (idempotent); its row must be held if accepted."""
        old = self.space_of.pop(bid, None)
        if old is not None:
            self.by_space[old].remove(bid)
            self._floor.pop(self.floor_of.get(old, -1), None)
        if not (accepted and space_id is not None and space_id in self.floor_of):
            return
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

    # reads (under the lock) ----------------------------------------------------------
    # ``ov``: this transaction's status writes by space over the committed state;
    # ``extra``: rows of binds not in ``row_of`` (its new bind).
    def accepted_of(self, sid: int, ov: Overlay | None) -> list[int]:
        base = self.by_space.get(sid) or []
        ch = ov.get(sid) if ov else None
        if not ch:
            return base
        keep = [b for b in base if ch.get(b, "accepted") == "accepted"]
        have = set(keep)
        keep += [b for b, st in ch.items() if st == "accepted" and b not in have]
        keep.sort(reverse=True)
        return keep

    def row(self, bid: int, extra: dict[int, int] | None) -> int:
        r = self.row_of.get(bid)
        if r is None:
            assert extra is not None, bid
            return extra[bid]
        return r

    def neighbour_rows(
        self,
        space_ids: list[int],
        per_space: int,
        ov: Overlay | None = None,
        extra: dict[int, int] | None = None,
    ) -> dict[int, list[int]]:
        out = {}
        for sid in space_ids:
            ids = self.accepted_of(sid, ov)
            if ids:
                out[sid] = [self.row(b, extra) for b in ids[:per_space]]
        return out

    def _floor_arrays(
        self, fid: int, ov: Overlay | None = None, extra: dict[int, int] | None = None
    ) -> FloorArrays:
        hit = None if ov else self._floor.get(fid)
        if hit is None:
            spaces = set(self.by_space) | set(ov or ())
            pairs = [
                (b, sid)
                for sid in spaces
                if self.floor_of.get(sid) == fid
                for b in self.accepted_of(sid, ov)
            ]
            pairs.sort(reverse=True)
            ids = np.fromiter((p[0] for p in pairs), np.int64, len(pairs))
            sps = np.fromiter((p[1] for p in pairs), np.int64, len(pairs))
            rows = np.fromiter((self.row(p[0], extra) for p in pairs), np.int64, len(pairs))
            hit = (ids, sps, rows)
            if not ov:
                self._floor[fid] = hit
        return hit

    def context_rows(
        self,
        exclude: int,
        per_floor: int,
        ov: Overlay | None = None,
        extra: dict[int, int] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The ``per_floor`` most recent accepted binds of every floor outside ``exclude``
        (as the SQL context per floor, floors in id order): (bind ids, rows)."""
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


class CacheRegistry:
    """The accepted-bind caches of one pipeline, one per building.

    ``max_binds``: a building with more accepted binds is filtered from SQL (no cache).
    """

    def __init__(self, *, enabled: bool = True, max_binds: int = 200_000) -> None:
        self.enabled = enabled
        self.max_binds = max_binds
        self.caches: dict[int, AcceptedCache] = {}
        self._lock = threading.Lock()

    def _cache_of(self, session: Session, building: BuildingRow) -> AcceptedCache:
        with self._lock:
            cache = self.caches.get(building.id)
            if cache is None or cache.plan_version != building.plan_version:
                floor_of = dict(
                    session.connection().execute(q.SPACE_FLOORS, {"bid": building.id}).all()
                )
                cache = AcceptedCache(building.id, building.plan_version, floor_of)
                self.caches[building.id] = cache
            return cache

    @contextmanager
    def validated(self, session: Session, building: BuildingRow) -> Iterator[AcceptedCache | None]:
        """The building's cache brought up to the committed version, its lock held for
        the ``with`` block; None: caching is off or the building is too large."""
        if not self.enabled:
            yield None
            return
        version = session.connection().scalar(q.VERSION, {"bid": building.id})
        if version is None:
            yield None
            return
        cache = self._cache_of(session, building)
        with cache.lock:
            usable = self._bring_up(session, cache, version)
            yield cache if usable else None

    def _bring_up(self, session: Session, cache: AcceptedCache, version: int) -> bool:
        """Bring ``cache`` (lock held) to the committed version; False: too large."""
        conn = session.connection()
        bid = cache.building_id
        try:
            if cache.version > version:
                # Another floor's bind committed between our version read and the cache
                # lock (PostgreSQL, READ COMMITTED): its commit is visible now, read again.
                version = int(conn.scalar(q.VERSION, {"bid": bid}) or 0)
            if cache.m.n > self.max_binds:  # grown past the bound: reload (or give up)
                cache.version = -1
            if cache.version == version:
                return True
            if cache.version < 0 or cache.version > version:
                if (conn.scalar(q.CACHE_COUNT, {"bid": bid}) or 0) > self.max_binds:
                    # Too large to hold: filter from SQL; keep only an empty, invalid cache.
                    cache._reset()
                    return False
                cache.reload(session, conn.execute(q.CACHE_FULL, {"bid": bid}))
            else:
                cache.apply(session, conn.execute(q.CACHE_DELTA, {"bid": bid, "v": cache.version}))
            cache.version = version
            return True
        except BaseException:
            cache.version = -1  # half applied: reload next time
            raise
