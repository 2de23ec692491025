"""UJIIndoorLoc: loader, organic binds, held-out splits and metrics.

Any CSV(.gz) in the UJIIndoorLoc layout is accepted: ``WAP001``..``WAP520`` RSSI in dBm
with ``100`` = not detected, ``LONGITUDE``/``LATITUDE`` (EPSG:3857 metres), ``FLOOR``,
``BUILDINGID``, ``SPACEID``, ``RELATIVEPOSITION``, ``USERID``, ``PHONEID``, ``TIMESTAMP``.
A *space* is (building, floor, SPACEID, RELATIVEPOSITION); each (space, user, phone) group of
training scans is one organic bind. Errors are in the data set's Mercator metres, as
published (multiply by ~0.766 for ground metres).
"""

from __future__ import annotations

import gzip
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oil.fingerprint.database import FingerprintDB
from oil.fingerprint.estimators import RSSIGrid

NOT_DETECTED = 100
META = ("LONGITUDE", "LATITUDE", "FLOOR", "BUILDINGID", "SPACEID", "RELATIVEPOSITION", "USERID", "PHONEID", "TIMESTAMP")
SPLITS: tuple[str, ...] = ("user", "phone", "time")


@dataclass(frozen=True, eq=False)
class UJIData:
    """Scans as arrays. ``rssi`` is (n, n_aps) dBm with NaN where the AP was not detected."""

    rssi: np.ndarray
    ap_ids: tuple[str, ...]
    x: np.ndarray
    y: np.ndarray
    floor: np.ndarray
    building: np.ndarray
    space: np.ndarray
    relpos: np.ndarray
    user: np.ndarray
    phone: np.ndarray
    timestamp: np.ndarray

    def __len__(self) -> int:
        return self.rssi.shape[0]

    def subset(self, idx: np.ndarray) -> UJIData:
        return UJIData(
            self.rssi[idx], self.ap_ids, *(getattr(self, f)[idx] for f in
            ("x", "y", "floor", "building", "space", "relpos", "user", "phone", "timestamp"))
        )

    @property
    def has_spaces(self) -> bool:
        """False for files without space labels (the official validation split: SPACEID=0)."""
        return bool(np.any(self.space != 0))

    def space_keys(self) -> np.ndarray:
        """``"building/floor/space/relpos"`` of each scan."""
        return np.char.add(
            np.char.add(np.char.add(self.building.astype(str), "/"), np.char.add(self.floor.astype(str), "/")),
            np.char.add(np.char.add(self.space.astype(str), "/"), self.relpos.astype(str)),
        )

    def bind_ids(self) -> np.ndarray:
        """One integer per (building, floor, space, relpos, user, phone) group (organic bind)."""
        keys = np.c_[self.building, self.floor, self.space, self.relpos, self.user, self.phone]
        return np.unique(keys, axis=0, return_inverse=True)[1].ravel()


def load_uji(path: str | Path) -> UJIData:
    """Read a UJIIndoorLoc-format CSV or CSV.gz file."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt") as fh:  # type: ignore[operator]
        text = fh.read()
    header, _, body = text.partition("\n")
    cols = [c.strip().strip('"') for c in header.split(",")]
    waps = [c for c in cols if c.startswith("WAP")]
    missing = [c for c in META if c not in cols]
    if not waps or missing:
        raise ValueError(f"{path} is not in UJIIndoorLoc format (missing: {missing or 'WAP columns'})")
    data = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2)
    if data.shape[1] != len(cols):
        raise ValueError(f"{path}: {data.shape[1]} values per row but {len(cols)} columns")
    ci = {c: i for i, c in enumerate(cols)}
    rssi = data[:, [ci[w] for w in waps]]
    rssi[rssi == NOT_DETECTED] = np.nan
    i = lambda c: data[:, ci[c]].astype(np.int64)
    return UJIData(
        rssi=rssi,
        ap_ids=tuple(waps),
        x=data[:, ci["LONGITUDE"]],
        y=data[:, ci["LATITUDE"]],
        floor=i("FLOOR"),
        building=i("BUILDINGID"),
        space=i("SPACEID"),
        relpos=i("RELATIVEPOSITION"),
        user=i("USERID"),
        phone=i("PHONEID"),
        timestamp=i("TIMESTAMP"),
    )


def build_db(data: UJIData, *, grid: RSSIGrid | None = None) -> FingerprintDB:
    """A :class:`FingerprintDB` of ``data`` added bind by bind (space centroid = mean x, y)."""
    db = FingerprintDB(grid)
    keys = data.space_keys()
    binds = data.bind_ids()
    order = np.argsort(binds, kind="stable")
    bounds = np.flatnonzero(np.diff(binds[order])) + 1
    for grp in np.split(order, bounds):
        g0 = grp[0]
        sid = str(keys[g0])
        if sid not in db:
            db.set_space_info(sid, building=str(data.building[g0]), floor=str(data.floor[g0]))
        db.add_matrix(sid, data.rssi[grp], data.ap_ids, positions=np.c_[data.x[grp], data.y[grp]])
    return db


def split(
    data: UJIData, kind: str, *, test_fraction: float = 0.25, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(train, test)`` of a held-out split of one file.

    ``user`` / ``phone``: whole users / phone models held out (drawn at random with ``seed``
    until at least ``test_fraction`` of the scans are held out); ``time``: the latest
    ``test_fraction`` of the scans by TIMESTAMP are held out.
    """
    if kind not in SPLITS:
        raise ValueError(f"unknown split {kind!r}; valid: {', '.join(SPLITS)}")
    n = len(data)
    if kind == "time":
        order = np.argsort(data.timestamp, kind="stable")
        cut = round(n * (1 - test_fraction))
        return np.sort(order[:cut]), np.sort(order[cut:])
    groups = data.user if kind == "user" else data.phone
    rng = np.random.default_rng(seed)
    ids, counts = np.unique(groups, return_counts=True)
    held: list[int] = []
    total = 0
    for j in rng.permutation(len(ids)):
        if total >= test_fraction * n:
            break
        if total + counts[j] > 0.5 * n:  # never hold out most of the file
            continue
        held.append(int(ids[j]))
        total += int(counts[j])
    test = np.isin(groups, held)
    return np.flatnonzero(~test), np.flatnonzero(test)


def metrics(
    truth: UJIData,
    pred_building: np.ndarray,
    pred_floor: np.ndarray,
    pred_xy: np.ndarray,
    pred_space: np.ndarray | None = None,
) -> dict[str, float | int | None]:
    """Hit rates and error statistics (Mercator metres, 2-D).

    ``floor_hit`` counts a scan when building and floor are both right; ``space_hit`` (None
    when ``truth`` has no space labels) when the full space key is right. Scans the method
    could not place (NaN position) count as misses and are excluded from the error figures
    (their number is ``n_unplaced``).
    """
    b_ok = pred_building == truth.building
    f_ok = b_ok & (pred_floor == truth.floor)
    err = np.hypot(pred_xy[:, 0] - truth.x, pred_xy[:, 1] - truth.y)
    placed = np.isfinite(err)
    e = err[placed]
    out: dict[str, float | int | None] = {
        "n_test": len(truth),
        "building_hit": float(b_ok.mean()),
        "floor_hit": float(f_ok.mean()),
        "space_hit": None,
        "mean_error_m": float(e.mean()) if e.size else None,
        "median_error_m": float(np.median(e)) if e.size else None,
        "p75_error_m": float(np.percentile(e, 75)) if e.size else None,
        "p95_error_m": float(np.percentile(e, 95)) if e.size else None,
        "n_unplaced": int((~placed).sum()),
    }
    if truth.has_spaces and pred_space is not None:
        out["space_hit"] = float(np.mean(pred_space == truth.space_keys()))
    return out
