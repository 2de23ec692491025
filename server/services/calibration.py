"""Per-device-model RSSI calibration of a building, learned from its accepted binds.

Thesis §4.4.1 (Eq. 4.4, ``s' = beta s + alpha``) applied to organic data, on the scale the
fingerprints are on. A building's fingerprints are built from the raw readings of every
phone model that bound there, pooled per (space, AP) (server/services/fingerprints.py), so
a scan must be mapped onto that pooled scale before it is compared with them. Each device
model (``DeviceRow.model`` of the bind's device) gets one transform onto it:
:func:`oil.localize.calibration.fit_to_fingerprints` on the per-(space, AP) means of the
model's accepted binds against the pooled means of all accepted binds of the same space,
over the pairs where *other* models' readings are in the pool too (co-location = same
space). Pairs differing by more than 20 dB are excluded (Eq. 4.4's rule); a model with
fewer than :data:`MIN_PAIRS` such pairs keeps the identity (``calibrated: false``, with its
``n_pairs``). Binds of devices whose model is ``"unknown"`` are in the pool but get no
transform (they are a mix of phones). Fingerprint building is unchanged: the client applies
its model's transform to its scans (client/_device.py, client/_localizer.py).

Pooled means are detection-weighted, as the fingerprints' counts are: per bind, its stored
mean per AP (``bind_features.mean``) times the number of its readings of that AP (the sum
of ``bind_features.counts``).

Cost and freshness: nothing is added to bind ingestion. The document is computed on a
request after the building's fingerprint version changed (the version increases in the
same transaction as any change to the accepted binds, server/services/organic.py) and kept
in the caller's in-process :class:`CalibrationCache`; while binds keep arriving, a document
younger than :data:`MIN_INTERVAL_S` is served as it is (its ``version`` and ETag name the
version it was learned at). One query lists the accepted binds (id, UUID, space, model);
features are decoded only for binds this process has not seen (per-bind contributions are
memoised by UUID: features never change), and the sums are vectorised (20,000 binds x 30
APs, 1,000 spaces, 16 models: see docs/server.md). Renaming a device's model does not bump
the version; the next change to the accepted binds does.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session

from oil.localize.calibration import MAX_PAIR_DIFFERENCE_DB, fit_to_fingerprints
from oil.organic.bind_vector import ApColumns
from server.models import BindFeatureRow, BindRow, BuildingRow, DeviceRow
from server.services.fingerprints import scope_version

#: Overlapping (space, AP) pairs a model needs before it is calibrated (else identity).
MIN_PAIRS = 20
#: Fit Eq. 4.4's slope too. Off by default: offsets only (``oil eval calibration`` on
#: UJIIndoorLoc, docs/localization.md "Devices"); ``?slope=true`` on the endpoint.
SLOPE = False
#: Device models that are not a model (no transform; their readings still pool).
UNKNOWN_MODELS = frozenset({"", "unknown"})
#: Seconds a computed document is served while newer binds arrive (CalibrationCache).
MIN_INTERVAL_S = 30.0
#: Part of the ETag: documents computed with other parameters are other documents.
PARAMS_TAG = f"p{MIN_PAIRS}"

_Q_ACCEPTED = (
    select(BindRow.id, BindRow.client_uuid, BindRow.space_id, DeviceRow.model)
    .join(DeviceRow, DeviceRow.id == BindRow.device_id)
    .where(
        BindRow.building_id == bindparam("bid"),
        BindRow.status == "accepted",
        BindRow.space_id.is_not(None),
    )
)
_Q_FEATURES = select(BindFeatureRow.bind_id, BindFeatureRow.mean, BindFeatureRow.counts).where(
    BindFeatureRow.bind_id.in_(bindparam("ids", expanding=True))
)
_CHUNK = 2000

#: A bind's readings as (interned AP ids, sum of dBm, number of readings) per AP.
Contribution = tuple[np.ndarray, np.ndarray, np.ndarray]
#: Per-bind contributions by bind UUID: a bind's features never change once stored, and
#: UUIDs are globally unique, so the memo is safe across databases. Bounded (cleared when
#: full). AP ids are this process's interning of BSSIDs.
_CONTRIB: dict[Any, Contribution] = {}
_CONTRIB_MAX = 200_000
_AP = ApColumns()


def etag(building: BuildingRow, version: int, slope: bool = SLOPE) -> str:
    return f'"cal-{building.id}-{version}-{PARAMS_TAG}{"s" if slope else "o"}"'


def _contribution(
    mean: dict[str, float] | None, counts: dict[str, list[int]] | None
) -> Contribution:
    """Detection-weighted readings of one bind: its mean per AP x its readings of the AP."""
    if not mean:
        z = np.zeros(0)
        return z.astype(np.int64), z, z
    counts = counts or {}
    cols = _AP.columns(mean)
    n = np.fromiter(
        ((sum(c) - c[0]) if (c := counts.get(a)) else 1 for a in mean), float, len(mean)
    )
    vals = np.fromiter(mean.values(), float, len(mean))
    keep = n > 0
    return cols[keep], vals[keep] * n[keep], n[keep]


def _contributions(session: Session, rows: list[Any]) -> list[Contribution | None]:
    """Each accepted bind's contribution, decoding features only for binds not memoised
    (None: a bind without stored features, skipped)."""
    out: list[Contribution | None] = [_CONTRIB.get(r.client_uuid) for r in rows]
    miss = {r.id: i for i, r in enumerate(rows) if out[i] is None}
    ids = list(miss)
    for k in range(0, len(ids), _CHUNK):
        feats = session.execute(_Q_FEATURES, {"ids": ids[k : k + _CHUNK]}).all()
        if len(_CONTRIB) + len(feats) > _CONTRIB_MAX:
            _CONTRIB.clear()
        for bid, mean, counts in feats:
            i = miss[bid]
            out[i] = _CONTRIB[rows[i].client_uuid] = _contribution(mean, counts)
    return out


def compute_calibration(
    session: Session,
    *,
    building: BuildingRow,
    version: int,
    min_pairs: int = MIN_PAIRS,
    slope: bool = SLOPE,
) -> dict[str, Any]:
    """The calibration document of ``building`` from its accepted binds (see module doc)."""
    rows = session.execute(_Q_ACCEPTED, {"bid": building.id}).all()
    contrib = _contributions(session, list(rows))
    used = [(r, c) for r, c in zip(rows, contrib, strict=True) if c is not None]
    names = sorted({r.model or "unknown" for r, _ in used})
    model_of = {m: j for j, m in enumerate(names)}
    spaces = {r.space_id for r, _ in used}
    space_of = {sid: i for i, sid in enumerate(sorted(spaces))}
    binds_of: dict[str, int] = {}
    for r, _ in used:
        binds_of[r.model or "unknown"] = binds_of.get(r.model or "unknown", 0) + 1
    lens = np.fromiter((c[0].size for _, c in used), np.int64, len(used))
    if lens.sum() > 0:
        ap_g = np.concatenate([c[0] for _, c in used])
        vs = np.concatenate([c[1] for _, c in used])
        cs = np.concatenate([c[2] for _, c in used])
        li = np.repeat(np.fromiter((space_of[r.space_id] for r, _ in used), np.int64), lens)
        mi = np.repeat(
            np.fromiter((model_of[r.model or "unknown"] for r, _ in used), np.int64), lens
        )
        aps, ai = np.unique(ap_g, return_inverse=True)
        ai = ai.ravel()
    else:
        li = mi = ai = np.zeros(0, dtype=np.int64)
        vs = cs = np.zeros(0)
        aps = np.zeros(0)
    shape = (len(space_of), len(aps))
    flat = li * shape[1] + ai
    size = shape[0] * shape[1]

    def grid(w: np.ndarray, sel: np.ndarray | None = None) -> np.ndarray:
        idx, ww = (flat, w) if sel is None else (flat[sel], w[sel])
        return np.bincount(idx, weights=ww, minlength=size).reshape(shape)

    pool_sum, pool_cnt = grid(vs), grid(cs)
    models: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, j in model_of.items():
        if name not in UNKNOWN_MODELS:
            sel = mi == j
            models[name] = (grid(vs, sel), grid(cs, sel))
    cal = fit_to_fingerprints(
        pool_sum, pool_cnt, models, in_pool=True, min_pairs=min_pairs, slope=slope
    )
    out_models: dict[str, dict[str, Any]] = {}
    for name in sorted(models):
        c = cal.transforms_.get(name)
        res = c.residual_db if c is not None else float("nan")
        out_models[name] = {
            "beta": c.beta if c is not None else 1.0,
            "alpha": c.alpha if c is not None else 0.0,
            "calibrated": c is not None,
            "n_pairs": cal.pairs_[name],
            "n_binds": binds_of.get(name, 0),
            "residual_db": None if not np.isfinite(res) else round(float(res), 3),
        }
    return {
        "building": building.name,
        "version": version,
        "scale": "fingerprints",
        "slope": slope,
        "min_pairs": min_pairs,
        "max_difference_db": MAX_PAIR_DIFFERENCE_DB,
        "n_binds": len(used),
        "models": out_models,
    }


@dataclass(frozen=True)
class CachedCalibration:
    version: int
    computed_at: float
    doc: dict[str, Any]


class CalibrationCache:
    """Each building's latest computed document, for the ``max_entries`` most recently
    used buildings (thread-safe: sync endpoints run in a thread pool).

    ``min_interval`` (seconds): a document younger than this is served although the
    building's version moved on (its own ``version`` and ETag say which it is), so a
    building taking binds continuously costs at most one computation per interval per
    worker; a calibration moves slowly with the binds. 0: always current.
    """

    def __init__(
        self, *, max_entries: int = 64, min_interval: float = MIN_INTERVAL_S, clock=time.monotonic
    ) -> None:
        self.max_entries = max_entries
        self.min_interval = min_interval
        self.clock = clock
        self._docs: OrderedDict[tuple[int, bool], CachedCalibration] = OrderedDict()
        self._lock = threading.Lock()

    def usable(
        self, building_id: int, version: int, slope: bool = SLOPE
    ) -> CachedCalibration | None:
        """The cached document if it is at ``version`` or younger than ``min_interval``."""
        key = (building_id, slope)
        with self._lock:
            hit = self._docs.get(key)
            if hit is None:
                return None
            if hit.version != version and self.clock() - hit.computed_at >= self.min_interval:
                return None
            self._docs.move_to_end(key)
            return hit

    def put(
        self, building_id: int, version: int, doc: dict[str, Any], slope: bool = SLOPE
    ) -> CachedCalibration:
        key = (building_id, slope)
        entry = CachedCalibration(version, self.clock(), doc)
        with self._lock:
            old = self._docs.get(key)
            if old is None or old.version <= version:  # never replace by an older one
                self._docs[key] = entry
            self._docs.move_to_end(key)
            while len(self._docs) > self.max_entries:
                self._docs.popitem(last=False)
        return entry

    def __len__(self) -> int:
        return len(self._docs)


def building_version(session: Session, *, building: BuildingRow) -> int:
    """The building's fingerprint version (what the calibration document is keyed on)."""
    return scope_version(session, building=building, floor=None)


def building_calibration(
    session: Session,
    *,
    building: BuildingRow,
    version: int,
    cache: CalibrationCache | None,
    slope: bool = SLOPE,
) -> CachedCalibration:
    """The document to serve at the building's ``version``: a usable cached one, or
    computed now (and cached)."""
    hit = cache.usable(building.id, version, slope) if cache is not None else None
    if hit is not None:
        return hit
    doc = compute_calibration(session, building=building, version=version, slope=slope)
    if cache is None:
        return CachedCalibration(version, 0.0, doc)
    return cache.put(building.id, version, doc, slope)
