"""The incremental fingerprint database: per-(space, AP) RSSI counts on the 1 dB grid.

Adding a bind's scans touches only that space's counts (§2.3.2: "the model update ...
requires only updating the histograms associated with a specific location"). Every change
bumps the database version and stamps the changed space with it, so a client holding
version ``v`` needs only the spaces stamped after ``v`` (see :mod:`oil.fingerprint.wire`).

A *scan* is a mapping ``{ap_id: rssi_dBm}`` of the access points heard; an AP not in the
mapping was not detected. The number of scans per space is kept, so the detection
probability of Eqs. 4.2-4.3 is ``sum(counts) / n_scans``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from oil.fingerprint.estimators import RSSIGrid


@dataclass
class SpaceFingerprint:
    """One space's counts. ``counts[ap]`` is an int64 row over the grid's bins.

    Parameters
    ----------
    space_id : str
    n_scans : int, default 0
        Scans added, those hearing nothing included (the denominator of Eq. 4.2).
    counts : dict of str to ndarray
        Per AP, readings per 1 dB bin.
    version : int, default 0
        The database version that last changed the space.
    position : (float, float), optional
        An explicit metric position.
    building, floor : str, optional
    pos_sum : (float, float, int)
        Running sums of located scans' positions (x, y, count).

    Examples
    --------
    >>> db = FingerprintDB()
    >>> db.add_scans("kitchen", [{"ap1": -50}], positions=[(2.0, 4.0)])
    >>> db.add_scans("kitchen", [{"ap1": -54}], positions=[(4.0, 6.0)])
    >>> fp = db.space("kitchen")
    >>> fp.n_scans, fp.version, fp.centroid
    (2, 2, (3.0, 5.0))
    """

    space_id: str
    n_scans: int = 0
    counts: dict[str, np.ndarray] = field(default_factory=dict)
    version: int = 0
    position: tuple[float, float] | None = None
    building: str | None = None
    floor: str | None = None
    # Running sums for a position learned from located scans (e.g. UJI's LONGITUDE/LATITUDE).
    pos_sum: tuple[float, float, int] = (0.0, 0.0, 0)

    @property
    def centroid(self) -> tuple[float, float] | None:
        """The explicit position if set, else the mean of the located scans, else ``None``."""
        if self.position is not None:
            return self.position
        sx, sy, n = self.pos_sum
        return (sx / n, sy / n) if n else None


@dataclass(frozen=True, eq=False)
class FingerprintArrays:
    """The database flattened into arrays for vectorised localization.

    Pairs (space, AP) with at least one reading are stored sorted by AP, so the pairs of
    AP ``a`` are ``ap_ptr[a]:ap_ptr[a+1]`` (CSR by AP).

    Parameters
    ----------
    grid : RSSIGrid
    space_ids, ap_ids : tuple of str
    n_scans : ndarray of int, shape (n_spaces,)
    positions : ndarray, shape (n_spaces, 2)
        NaN when unknown.
    buildings, floors : tuple of str or None
    pair_space, pair_ap : ndarray of int32, shape (n_pairs,)
    counts : ndarray of int32, shape (n_pairs, n_bins)
    ap_ptr : ndarray of int64, shape (n_aps + 1,)

    Examples
    --------
    >>> db = FingerprintDB()
    >>> db.add_scans("hall", [{"ap1": -50, "ap2": -70}])
    >>> db.add_scans("lab", [{"ap2": -60}, {}])
    >>> fa = db.to_arrays()
    >>> fa.ap_ids, fa.n_scans.tolist(), fa.ap_ptr.tolist()
    (('ap1', 'ap2'), [1, 2], [0, 1, 3])
    >>> [fa.space_ids[s] for s in fa.pair_space[fa.ap_ptr[1]:fa.ap_ptr[2]]]  # who hears ap2
    ['hall', 'lab']
    """

    grid: RSSIGrid
    space_ids: tuple[str, ...]
    ap_ids: tuple[str, ...]
    n_scans: np.ndarray  # (n_spaces,) int
    positions: np.ndarray  # (n_spaces, 2) float, NaN when unknown
    buildings: tuple[str | None, ...]
    floors: tuple[str | None, ...]
    pair_space: np.ndarray  # (n_pairs,) int32
    pair_ap: np.ndarray  # (n_pairs,) int32
    counts: np.ndarray  # (n_pairs, n_bins) int32
    ap_ptr: np.ndarray  # (n_aps + 1,) int64

    @property
    def n_spaces(self) -> int:
        """Number of spaces."""
        return len(self.space_ids)

    @property
    def n_aps(self) -> int:
        """Number of APs."""
        return len(self.ap_ids)

    @property
    def n_detected(self) -> np.ndarray:
        """Readings per (space, AP) pair: the numerator of the detection probability."""
        return self.counts.sum(axis=1)


class FingerprintDB:
    """Incremental per-(space, AP) RSSI counts.

    Parameters
    ----------
    grid : RSSIGrid, default=RSSIGrid()
        The 1 dB bin grid the counts live on.

    Examples
    --------
    >>> db = FingerprintDB()
    >>> db.add_scans("32-G825", [{"aa:bb": -60, "cc:dd": -71}, {"aa:bb": -62}])
    >>> db.space("32-G825").n_scans, int(db.space("32-G825").counts["aa:bb"].sum())
    (2, 2)
    """

    def __init__(self, grid: RSSIGrid | None = None) -> None:
        self.grid = grid or RSSIGrid()
        self.version = 0
        self._spaces: dict[str, SpaceFingerprint] = {}
        self._removed: dict[str, int] = {}  # space_id -> version at removal

    # -- reading -------------------------------------------------------------------------
    @property
    def space_ids(self) -> list[str]:
        return list(self._spaces)

    def __len__(self) -> int:
        return len(self._spaces)

    def __contains__(self, space_id: object) -> bool:
        return space_id in self._spaces

    def space(self, space_id: str) -> SpaceFingerprint:
        try:
            return self._spaces[space_id]
        except KeyError:
            raise KeyError(f"no fingerprint for space {space_id!r}") from None

    def changed_since(self, version: int) -> tuple[list[str], list[str]]:
        """Spaces changed, and spaces removed, after ``version``."""
        changed = [s for s, fp in self._spaces.items() if fp.version > version]
        removed = [s for s, v in self._removed.items() if v > version and s not in self._spaces]
        return changed, removed

    # -- writing -------------------------------------------------------------------------
    def _touch(self, space_id: str) -> SpaceFingerprint:
        fp = self._spaces.get(space_id)
        if fp is None:
            fp = self._spaces[space_id] = SpaceFingerprint(space_id)
            self._removed.pop(space_id, None)
        self.version += 1
        fp.version = self.version
        return fp

    def set_space_info(
        self,
        space_id: str,
        *,
        position: tuple[float, float] | None = None,
        building: str | None = None,
        floor: str | None = None,
    ) -> None:
        """Attach metadata (a metric position, building and floor labels) to a space."""
        fp = self._touch(space_id)
        if position is not None:
            fp.position = (float(position[0]), float(position[1]))
        if building is not None:
            fp.building = str(building)
        if floor is not None:
            fp.floor = str(floor)

    def add_scans(
        self,
        space_id: str,
        scans: Iterable[Mapping[str, float]],
        *,
        positions: Sequence[tuple[float, float]] | None = None,
    ) -> None:
        """Add one bind's scans to ``space_id`` (only that space's counts change)."""
        scans = list(scans)
        aps = sorted({a for s in scans for a in s})
        mat = np.full((len(scans), len(aps)), np.nan)
        col = {a: j for j, a in enumerate(aps)}
        for i, s in enumerate(scans):
            for a, v in s.items():
                mat[i, col[a]] = v
        self.add_matrix(space_id, mat, aps, positions=positions)

    def add_matrix(
        self,
        space_id: str,
        rssi: np.ndarray,
        ap_ids: Sequence[str],
        *,
        positions: np.ndarray | Sequence[tuple[float, float]] | None = None,
    ) -> None:
        """Add scans given as a matrix ``(n_scans, len(ap_ids))`` of dBm, NaN = not heard."""
        m = np.asarray(rssi, dtype=float)
        if m.ndim != 2 or m.shape[1] != len(ap_ids):
            raise ValueError(f"rssi must be (n_scans, {len(ap_ids)}), got {m.shape}")
        fp = self._touch(space_id)
        fp.n_scans += m.shape[0]
        heard = ~np.isnan(m)
        cols = np.flatnonzero(heard.any(axis=0))
        nb = self.grid.n_bins
        for j in cols:
            bins = self.grid.index(m[heard[:, j], j])
            row = np.bincount(bins, minlength=nb).astype(np.int64)
            ap = str(ap_ids[int(j)])
            old = fp.counts.get(ap)
            fp.counts[ap] = row if old is None else old + row
        if positions is not None:
            p = np.asarray(positions, dtype=float).reshape(-1, 2)
            sx, sy, n = fp.pos_sum
            fp.pos_sum = (sx + float(p[:, 0].sum()), sy + float(p[:, 1].sum()), n + len(p))

    def put_space(self, fp: SpaceFingerprint) -> None:
        """Replace a space's fingerprint wholesale (used by delta merges), keeping its version."""
        self._spaces[fp.space_id] = fp
        self._removed.pop(fp.space_id, None)
        self.version = max(self.version, fp.version)

    def remove_space(self, space_id: str, *, version: int | None = None) -> None:
        """Forget a space (e.g. its binds were all rejected)."""
        self._spaces.pop(space_id, None)
        if version is None:
            self.version += 1
            version = self.version
        else:
            self.version = max(self.version, version)
        self._removed[space_id] = version

    # -- compiling -----------------------------------------------------------------------
    def to_arrays(self, *, ap_ids: Sequence[str] | None = None) -> FingerprintArrays:
        """Flatten into :class:`FingerprintArrays` (CSR by AP) for the localizer."""
        space_ids = tuple(self._spaces)
        if ap_ids is None:
            ap_ids = sorted({a for fp in self._spaces.values() for a in fp.counts})
        ap_ids = tuple(ap_ids)
        ap_col = {a: j for j, a in enumerate(ap_ids)}
        ps, pa, rows = [], [], []
        for i, sid in enumerate(space_ids):
            for a, row in self._spaces[sid].counts.items():
                j = ap_col.get(a)
                if j is not None and row.any():
                    ps.append(i)
                    pa.append(j)
                    rows.append(row)
        nb = self.grid.n_bins
        pair_space = np.asarray(ps, dtype=np.int32)
        pair_ap = np.asarray(pa, dtype=np.int32)
        counts = np.asarray(rows, dtype=np.int32).reshape(-1, nb)
        order = np.lexsort((pair_space, pair_ap))
        pair_space, pair_ap, counts = pair_space[order], pair_ap[order], counts[order]
        ap_ptr = np.zeros(len(ap_ids) + 1, dtype=np.int64)
        np.cumsum(np.bincount(pair_ap, minlength=len(ap_ids)), out=ap_ptr[1:])
        pos = np.full((len(space_ids), 2), np.nan)
        for i, sid in enumerate(space_ids):
            c = self._spaces[sid].centroid
            if c is not None:
                pos[i] = c
        return FingerprintArrays(
            grid=self.grid,
            space_ids=space_ids,
            ap_ids=ap_ids,
            n_scans=np.array([self._spaces[s].n_scans for s in space_ids], dtype=np.int64),
            positions=pos,
            buildings=tuple(self._spaces[s].building for s in space_ids),
            floors=tuple(self._spaces[s].floor for s in space_ids),
            pair_space=pair_space,
            pair_ap=pair_ap,
            counts=counts,
            ap_ptr=ap_ptr,
        )
