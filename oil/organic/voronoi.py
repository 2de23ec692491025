"""Discrete Voronoi spatial uncertainty per floor (thesis §3.1.1, Eq. 3.1).

Bound spaces (spaces with at least one accepted bind) are the sites. Every space of the
floor belongs to the cell of the nearest bound centroid (ties: the lowest space index).
For each bound space b:

* ``n(b)`` — the number of unbound spaces in its cell (Algorithm 1's uncertainty);
* ``r(b) = max_{l_c in V(p)} d(l_c, p)`` over the unbound spaces of the cell (Eq. 3.1).

Incremental updates, exact (a property test compares them with :meth:`full_recompute`):

* ``add_site(p)``: a space q can move to p only if ``d(q, p) <= d(q, s)`` for its site s,
  which needs ``d(s, p) <= 2 * reach(s)`` (reach = farthest member of s's cell). Only the
  members of those cells are looked at.
* ``remove_site(p)``: p's members go to their nearest remaining site; with s0 the remaining
  site nearest p, that site lies within ``2 * reach(p) + d(p, s0)`` of p, so only those
  sites are candidates and only p's members are looked at.

Distances are squared Euclidean on the centroids, computed the same way everywhere so ties
resolve identically.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

NO_SITE = -1


class VoronoiFloor:
    """Discrete Voronoi diagram of one floor's spaces with incremental site updates.

    Parameters
    ----------
    centroids : array (n, 2)
        Space centroids in metres.
    names : sequence of str, optional
        Space names (default ``"0".."n-1"``).

    Examples
    --------
    Four spaces in a row; binding ``a`` puts every space in its cell, binding ``d`` then
    moves only the spaces nearer to ``d``:

    >>> vf = VoronoiFloor(np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 0.0], [6.0, 0.0]]), "abcd")
    >>> vf.add_site("a")
    >>> vf.n("a"), vf.r("a")  # Eq. 3.1: unbound spaces of the cell, farthest distance
    (3, 6.0)
    >>> vf.add_site("d")
    >>> vf.to_state()["site"], vf.coverage
    ({'a': 'a', 'b': 'a', 'c': 'd', 'd': 'd'}, 0.5)
    """

    def __init__(self, centroids: np.ndarray, names: Sequence[str] | None = None) -> None:
        self.xy = np.asarray(centroids, dtype=float).reshape(-1, 2)
        n = len(self.xy)
        self.names = tuple(names) if names is not None else tuple(str(i) for i in range(n))
        if len(self.names) != n:
            raise ValueError("one name per centroid")
        self.index = {s: i for i, s in enumerate(self.names)}
        self.bound = np.zeros(n, dtype=bool)
        self.owner = np.full(n, NO_SITE, dtype=np.int64)
        self.dist2 = np.full(n, np.inf)
        self.members: dict[int, np.ndarray] = {}
        self.reach2 = np.zeros(n)  # per site: squared distance to its farthest member
        self.version = 0
        self.work = 0  # spaces looked at by incremental updates (for benchmarks)

    def __len__(self) -> int:
        return len(self.xy)

    def _d2(self, idx: np.ndarray, site: int) -> np.ndarray:
        d = self.xy[idx] - self.xy[site]
        return d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]

    def _i(self, space: int | str) -> int:
        return self.index[space] if isinstance(space, str) else int(space)

    # --- incremental ---------------------------------------------------------------
    def add_site(self, space: int | str) -> None:
        """Mark a space bound and update the cells it takes spaces from."""
        p = self._i(space)
        if self.bound[p]:
            return
        sites = np.flatnonzero(self.bound)
        if len(sites):
            dd = self.xy[sites] - self.xy[p]
            d2s = dd[:, 0] * dd[:, 0] + dd[:, 1] * dd[:, 1]
            reach = self.reach2[sites]
            cand = sites[d2s <= 4.0 * reach * (1 + 1e-9) + 1e-12]  # d(s,p) <= 2 reach(s)
            parts = [self.members[s] for s in cand]
            pool = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
            if self.owner[p] == NO_SITE or not len(pool):  # cannot happen once a site exists
                pool = np.union1d(pool, [p])
        else:
            pool = np.arange(len(self.xy))  # first site: every space
        self.work += len(pool)
        d2 = self._d2(pool, p)
        cur = self.dist2[pool]
        own = self.owner[pool]
        take = (d2 < cur) | ((d2 == cur) & ((own == NO_SITE) | (p < own)))
        moved = pool[take]
        self.owner[moved] = p
        self.dist2[moved] = d2[take]
        for s in np.unique(own[take]):
            if s == NO_SITE:
                continue
            m = self.members[s]
            keep = m[self.owner[m] == s]
            self.members[s] = keep
            self.reach2[s] = float(self.dist2[keep].max()) if len(keep) else 0.0
        self.members[p] = np.sort(moved)
        self.reach2[p] = float(d2[take].max()) if len(moved) else 0.0
        self.bound[p] = True
        self.version += 1

    def remove_site(self, space: int | str) -> None:
        """Mark a space unbound (it lost its last accepted bind); reassign its cell."""
        p = self._i(space)
        if not self.bound[p]:
            return
        self.bound[p] = False
        mem = self.members.pop(p)
        r2 = float(self.reach2[p])
        self.reach2[p] = 0.0
        self.version += 1
        self.work += len(mem)
        if not self.members:
            self.owner[mem] = NO_SITE
            self.dist2[mem] = np.inf
            return
        sites = np.flatnonzero(self.bound)
        dd = self.xy[sites] - self.xy[p]
        ds = np.sqrt(dd[:, 0] * dd[:, 0] + dd[:, 1] * dd[:, 1])
        cand = np.sort(sites[ds <= 2.0 * np.sqrt(r2) + ds.min() + 1e-9])
        diff = self.xy[mem][:, None, :] - self.xy[cand][None, :, :]
        d2 = diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1]
        best = np.argmin(d2, axis=1)  # first minimum = lowest site index (cand sorted)
        new_own = cand[best]
        self.owner[mem] = new_own
        self.dist2[mem] = d2[np.arange(len(mem)), best]
        for s in np.unique(new_own):
            got = mem[new_own == s]
            self.members[s] = np.sort(np.concatenate([self.members[s], got]))
            self.reach2[s] = max(float(self.reach2[s]), float(self.dist2[got].max()))

    def set_bound(self, bound_spaces: Sequence[int | str]) -> None:
        """Bring the bound set to exactly ``bound_spaces`` with incremental updates."""
        want = np.zeros(len(self), dtype=bool)
        want[[self._i(s) for s in bound_spaces]] = True
        for i in np.flatnonzero(self.bound & ~want):
            self.remove_site(int(i))
        for i in np.flatnonzero(want & ~self.bound):
            self.add_site(int(i))

    # --- reference -----------------------------------------------------------------
    def full_recompute(self) -> tuple[np.ndarray, np.ndarray]:
        """``(owner, dist2)`` recomputed from scratch for the current bound set."""
        sites = np.flatnonzero(self.bound)
        n = len(self)
        if len(sites) == 0:
            return np.full(n, NO_SITE, dtype=np.int64), np.full(n, np.inf)
        owner = np.empty(n, dtype=np.int64)
        dist2 = np.empty(n)
        sx, sy = self.xy[sites, 0], self.xy[sites, 1]
        step = max(1, 2_000_000 // len(sites))  # bounded memory
        for a in range(0, n, step):
            dx = self.xy[a : a + step, 0, None] - sx[None, :]
            dy = self.xy[a : a + step, 1, None] - sy[None, :]
            d2 = dx * dx + dy * dy
            best = np.argmin(d2, axis=1)
            owner[a : a + step] = sites[best]
            dist2[a : a + step] = d2[np.arange(len(best)), best]
        return owner, dist2

    # --- Eq. 3.1 -------------------------------------------------------------------
    def cell(self, site: int | str) -> np.ndarray:
        """Space indices in the cell of a bound space."""
        return self.members.get(self._i(site), np.zeros(0, dtype=np.int64))

    def unbound_in_cell(self, site: int | str) -> np.ndarray:
        """Unbound spaces of a site's cell, nearest to the site first."""
        s = self._i(site)
        m = self.cell(s)
        m = m[~self.bound[m]]
        return m[np.argsort(self.dist2[m], kind="stable")]

    def n(self, site: int | str) -> int:
        """n(b): unbound spaces in the cell of bound space b."""
        return len(self.unbound_in_cell(site))

    def r(self, site: int | str) -> float:
        """r(b), Eq. 3.1: distance from b to the farthest unbound space of its cell."""
        m = self.unbound_in_cell(site)
        return float(np.sqrt(self.dist2[m].max())) if len(m) else 0.0

    def site_of(self, space: int | str) -> int:
        """The bound space whose cell holds ``space`` (NO_SITE when nothing is bound)."""
        return int(self.owner[self._i(space)])

    @property
    def coverage(self) -> float:
        """Fraction of the floor's spaces that are bound."""
        return float(self.bound.mean()) if len(self) else 0.0

    def to_dict(self) -> dict[str, Any]:
        """Serialisable form for the coverage endpoint: per site n, r and its cell."""
        sites = {}
        for s in sorted(self.members):
            un = self.unbound_in_cell(s)
            sites[self.names[s]] = {
                "n": len(un),
                "r": float(np.sqrt(self.dist2[un].max())) if len(un) else 0.0,
                "centroid": [float(v) for v in self.xy[s]],
                "unbound": [self.names[j] for j in un],
            }
        return {
            "version": self.version,
            "coverage": self.coverage,
            "n_spaces": len(self),
            "sites": sites,
        }

    # --- state (additive: how the server stores a floor's diagram) -----------------
    def _adopt(self, bound: np.ndarray, owner: np.ndarray) -> None:
        """Set the bound mask and the owners; distances, members and reaches follow."""
        self.bound = np.asarray(bound, dtype=bool).copy()
        self.owner = np.asarray(owner, dtype=np.int64).copy()
        has = self.owner != NO_SITE
        self.dist2 = np.full(len(self), np.inf)
        if has.any():
            d = self.xy[has] - self.xy[self.owner[has]]
            self.dist2[has] = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
        self.reach2 = np.zeros(len(self))
        self.members = {}
        idx = np.flatnonzero(has)
        if len(idx):
            order = idx[np.argsort(self.owner[idx], kind="stable")]  # by site, then index
            own = self.owner[order]
            cuts = np.flatnonzero(np.diff(own)) + 1
            for grp in np.split(order, cuts):
                s = int(self.owner[grp[0]])
                self.members[s] = grp
                self.reach2[s] = float(self.dist2[grp].max())
        for b in np.flatnonzero(self.bound):  # a bound space that owns nothing (a tie)
            self.members.setdefault(int(b), np.zeros(0, dtype=np.int64))

    @classmethod
    def from_bound(
        cls,
        centroids: np.ndarray,
        names: Sequence[str] | None = None,
        bound: Sequence[int | str] = (),
    ) -> VoronoiFloor:
        """A diagram with ``bound`` as its sites, by one full recompute."""
        vf = cls(centroids, names)
        mask = np.zeros(len(vf), dtype=bool)
        mask[[vf._i(s) for s in bound if not isinstance(s, str) or s in vf.index]] = True
        vf.bound = mask
        owner, _ = vf.full_recompute()
        vf._adopt(mask, owner)
        return vf

    @classmethod
    def from_state(
        cls, centroids: np.ndarray, names: Sequence[str], state: dict[str, Any] | None
    ) -> VoronoiFloor:
        """Rebuild from :meth:`to_state` output (``{"bound": [...], "site": {space:
        site|None}}``) in O(n), with no distance search. A state that does not fit the
        spaces (another plan, missing or inconsistent entries) is recomputed from its
        bound set instead."""
        vf = cls(centroids, names)
        state = state or {}
        bound_names = [b for b in state.get("bound", []) if b in vf.index]
        site = state.get("site") or {}
        if set(site) != set(vf.names):
            return cls.from_bound(centroids, names, bound_names)
        mask = np.zeros(len(vf), dtype=bool)
        mask[[vf.index[b] for b in bound_names]] = True
        owner = np.fromiter(
            (vf.index.get(site[n], -2) if site[n] is not None else NO_SITE for n in vf.names),
            dtype=np.int64,
            count=len(vf),
        )
        ok = (owner >= 0) & mask[np.maximum(owner, 0)]
        if (mask.any() and not ok.all()) or (not mask.any() and (owner != NO_SITE).any()):
            return cls.from_bound(centroids, names, bound_names)
        vf._adopt(mask, owner)
        return vf

    def to_state(self) -> dict[str, Any]:
        """``{"bound": sorted bound names, "site": {space: its site's name, or None}}``."""
        return {
            "bound": sorted(self.names[i] for i in np.flatnonzero(self.bound)),
            "site": {
                n: (self.names[o] if o != NO_SITE else None)
                for n, o in zip(self.names, self.owner.tolist(), strict=True)
            },
        }
