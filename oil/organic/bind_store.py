"""In-process state for the erroneous-bind filter: binds, statuses, neighbours.

The server keeps the same state in SQL; this class is what the simulator and the
evaluations use, and a reference for the server's bind transaction:

1. store the new bind (status pending),
2. :meth:`BindFilter.examine` its space with the neighbours' accepted binds,
3. if the space's accepted set changed, re-examine at most ``max_reexamine`` neighbours,
   nearest first, *without* recursing further (bounded: one bind cannot cascade),
4. rebuild fingerprints of the spaces whose accepted set changed.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping, Sequence
from typing import cast

import numpy as np

from oil.floorplan.model import Building
from oil.organic.bind_filter import ACCEPTED, REJECTED, BindFilter, Binds, Decision
from oil.organic.signal_distance import signal_stats


def neighbour_graph(
    centroids: Mapping[str, tuple[float, float]],
    floors: Mapping[str, Hashable],
    radius: float,
    links: Iterable[tuple[str, str]] = (),
) -> dict[str, tuple[str, ...]]:
    """Neighbours of every space: same floor within ``radius`` or linked (e.g. by a portal),
    nearest first. Vectorised per floor.

    Parameters
    ----------
    centroids : mapping of space name to (x, y)
        Space centroids in metres.
    floors : mapping of space name to a floor key
        Only spaces of one floor are neighbours by distance.
    radius : float
        Neighbour distance in metres.
    links : iterable of (space, space), optional
        Pairs that are neighbours whatever their distance (both ways).

    Returns
    -------
    dict of space name to tuple of space names

    Examples
    --------
    >>> centroids = {"a": (0.0, 0.0), "b": (5.0, 0.0), "c": (30.0, 0.0)}
    >>> neighbour_graph(centroids, dict.fromkeys(centroids, 0), 10.0, links=[("b", "c")])
    {'a': ('b',), 'b': ('a', 'c'), 'c': ('b',)}
    """
    names = list(centroids)
    xy = np.array([centroids[s] for s in names], dtype=float).reshape(-1, 2)
    fl = np.array([hash(floors[s]) for s in names])
    out: dict[str, list[tuple[float, str]]] = {s: [] for s in names}
    for f in np.unique(fl):
        idx = np.flatnonzero(fl == f)
        d = np.linalg.norm(xy[idx, None] - xy[None, idx], axis=2)
        for i, row in zip(idx, d, strict=True):
            near = np.flatnonzero(row <= radius)
            out[names[i]] = [(row[j], names[idx[j]]) for j in near if idx[j] != i]
    pos = dict(zip(names, xy, strict=True))
    for a, b in links:
        if a in out and b in out and a != b:
            dist = float(np.linalg.norm(pos[a] - pos[b]))
            for x, y in ((a, b), (b, a)):
                if all(n != y for _, n in out[x]):
                    out[x].append((dist, y))
    return {s: tuple(n for _, n in sorted(v)) for s, v in out.items()}


def building_neighbours(building: Building, radius: float = 20.0) -> dict[str, tuple[str, ...]]:
    """:func:`neighbour_graph` of a floor-plan building: portals plus same-floor radius.

    Parameters
    ----------
    building : Building
    radius : float, default 20.0
        Metres between centroids.

    Returns
    -------
    dict of space name to tuple of space names
        Nearest first.

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> nb = building_neighbours(Building.example(), radius=5.0)
    >>> nb["R1"], nb["X"]  # R1's doors lead to C and R2; X's centroid is 3.6 m from C's
    (('C', 'R2'), ('C',))
    """
    cents, floors = {}, {}
    for f in building.floors:
        for s in f.spaces:
            cents[s.name] = s.centroid
            floors[s.name] = f.name
    links = [(p.source, p.target) for p in building.portals() if not p.is_vertical]
    return neighbour_graph(cents, floors, radius, links)


class BindStore:
    """Binds of one deployment with their statuses, filtered as they arrive.

    Parameters
    ----------
    bind_filter : BindFilter
    neighbours : mapping space -> neighbour spaces (nearest first)
    n_aps : int
        Width of the bind vectors.
    groups : mapping space -> group (e.g. building); the contrast method's context is the
        accepted binds of the same group. Default: one group.
    reexamine : {"changed", "always"}, default="changed"
        Re-examine neighbours only when the space's accepted set changed (thesis), or
        after every bind (more recall while the database is sparse; still bounded).

    Examples
    --------
    The hall holds one bind; of the kitchen's three, the third disagrees with the others
    and with the hall:

    >>> from oil.organic.bind_filter import BindFilter
    >>> store = BindStore(BindFilter(), {"kitchen": ("hall",), "hall": ("kitchen",)}, n_aps=2)
    >>> _ = store.add("hall", "n", np.array([-51.0, -79.0]))
    >>> for bind, v in zip("abc", ([-50, -80], [-52, -78], [-85, -45])):
    ...     decisions = store.add("kitchen", bind, np.array(v, float))
    >>> [store.status(b) for b in "nabc"], decisions[0].reason
    (['accepted', 'accepted', 'accepted', 'rejected'], 'eq3.4')
    """

    def __init__(
        self,
        bind_filter: BindFilter,
        neighbours: Mapping[str, Sequence[str]],
        n_aps: int,
        groups: Mapping[str, Hashable] | None = None,
        reexamine: str = "changed",
    ) -> None:
        self.filter = bind_filter
        self.neighbours = neighbours
        self.n_aps = n_aps
        self.groups = groups or {}
        self.reexamine = reexamine
        self._vec = np.empty((64, n_aps))
        self._acc = np.zeros(64, dtype=bool)
        self._sq = np.zeros(64)
        self._nh = np.zeros(64)
        self._grp = np.zeros(64, dtype=np.int64)
        self._sidx = np.zeros(64, dtype=np.int64)
        self._group_codes: dict[Hashable, int] = {}
        self._space_codes: dict[str, int] = {}
        self.ids: list[Hashable] = []
        self.spaces: list[str] = []
        self.users: list[Hashable] = []
        self.devices: list[Hashable] = []
        self._rows: dict[str, list[int]] = {}
        self._row_of: dict[Hashable, int] = {}
        self.examined = 0

    def __len__(self) -> int:
        return len(self.ids)

    # --- state ---------------------------------------------------------------------
    @property
    def accepted(self) -> np.ndarray:
        """Accepted flag of every bind, in insertion order."""
        return self._acc[: len(self.ids)].copy()

    @property
    def vectors(self) -> np.ndarray:
        return self._vec[: len(self.ids)]

    def status(self, bind_id: Hashable) -> str:
        return ACCEPTED if self._acc[self._row_of[bind_id]] else REJECTED

    def binds_of(self, space: str, accepted_only: bool = False) -> Binds:
        rows = self._rows.get(space, [])
        if accepted_only:
            rows = [r for r in rows if self._acc[r]]
        return Binds(
            tuple(self.ids[r] for r in rows),
            self._vec[rows] if rows else np.empty((0, self.n_aps)),
            tuple(self.users[r] for r in rows),
            tuple(self.devices[r] for r in rows),
        )

    def accepted_spaces(self) -> set[str]:
        return {s for s, rows in self._rows.items() if any(self._acc[r] for r in rows)}

    def _context(self, space: str) -> Binds | None:
        if self.filter.method != "contrast":
            return None
        n = len(self.ids)
        g = self._group_codes.get(self.groups.get(space), -1)
        s = self._space_codes.get(space, -1)
        mask = self._acc[:n] & (self._grp[:n] == g) & (self._sidx[:n] != s)
        rows = np.flatnonzero(mask)
        ids = cast(Sequence[Hashable], rows)  # an index array serves as the ids
        return Binds(ids, self._vec[rows], stats=(self._sq[rows], self._nh[rows]))

    # --- operations ----------------------------------------------------------------
    def add(
        self,
        space: str,
        bind_id: Hashable,
        vector: np.ndarray,
        user: Hashable = None,
        device: Hashable = None,
    ) -> list[Decision]:
        """Store a bind and run the filter (its space, then bounded neighbours)."""
        if bind_id in self._row_of:
            raise ValueError(f"duplicate bind id {bind_id!r}")
        row = len(self.ids)
        if row == len(self._vec):
            self._vec = np.vstack([self._vec, np.empty_like(self._vec)])
            self._acc = np.concatenate([self._acc, np.zeros_like(self._acc)])
            self._grp = np.concatenate([self._grp, np.zeros_like(self._grp)])
            self._sq = np.concatenate([self._sq, np.zeros_like(self._sq)])
            self._nh = np.concatenate([self._nh, np.zeros_like(self._nh)])
            self._sidx = np.concatenate([self._sidx, np.zeros_like(self._sidx)])
        self._vec[row] = vector
        sq, nh = signal_stats(self._vec[row])
        self._sq[row], self._nh[row] = sq[0], nh[0]
        self._acc[row] = True
        self.ids.append(bind_id)
        self.spaces.append(space)
        self.users.append(user)
        self.devices.append(device)
        g = self.groups.get(space)
        self._grp[row] = self._group_codes.setdefault(g, len(self._group_codes))
        self._sidx[row] = self._space_codes.setdefault(space, len(self._space_codes))
        self._rows.setdefault(space, []).append(row)
        self._row_of[bind_id] = row
        decision, changed = self._examine(space, new=row)
        out = [decision]
        if changed or self.reexamine == "always":
            out += self.reexamine_neighbours(space)
        return out

    def _examine(self, space: str, new: int | None = None) -> tuple[Decision, bool]:
        rows = self._rows.get(space, [])
        before = self._acc[rows].copy()
        if new is not None:
            before[rows.index(new)] = False  # a new bind counts as "not yet accepted"
        nb = {}
        for m in self.neighbours.get(space, ()):
            r = self._rows.get(m)
            if r:
                ra = np.asarray(r)
                ra = ra[self._acc[ra]]
                if len(ra):  # ids are store rows here: only the vectors matter
                    nb[m] = Binds(ra, self._vec[ra])
        d = self.filter.examine(space, self.binds_of(space), nb, self._context(space))
        self._acc[rows] = d.accepted
        self.examined += 1
        return d, bool((before != d.accepted).any())

    def examine(self, space: str) -> Decision:
        return self._examine(space)[0]

    def reexamine_neighbours(self, space: str, budget: int | None = None) -> list[Decision]:
        """Re-examine at most ``budget`` (default ``max_reexamine``) neighbours with binds,
        nearest first; never recurses."""
        budget = self.filter.max_reexamine if budget is None else budget
        todo = [m for m in self.neighbours.get(space, ()) if m in self._rows][:budget]
        return [self._examine(m)[0] for m in todo]

    def reclassify(self, spaces: Iterable[str] | None = None, passes: int = 1) -> int:
        """Re-run the filter over spaces (default all); returns binds whose status changed."""
        spaces = list(self._rows) if spaces is None else list(spaces)
        start = self.accepted
        for _ in range(passes):
            for s in spaces:
                self._examine(s)
        return int((start != self.accepted).sum())
