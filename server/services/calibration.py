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

Cost and freshness: nothing is added to bind ingestion. The document is computed on the
first request after the building's fingerprint version changed (the version increases in
the same transaction as any change to the accepted binds, server/services/organic.py) and
kept in the caller's in-process cache under ``(building id, version)``; one query over the
building's accepted binds and their features. (Renaming a device's model does not bump the
version; the next accepted bind does.)
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any

import numpy as np
from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session

from oil.localize.calibration import MAX_PAIR_DIFFERENCE_DB, fit_to_fingerprints
from server.models import BindFeatureRow, BindRow, BuildingRow, DeviceRow
from server.services.fingerprints import scope_version

#: Overlapping (space, AP) pairs a model needs before it is calibrated (else identity).
MIN_PAIRS = 20
#: Fit Eq. 4.4's slope too. Off: offsets only (``oil eval calibration`` on UJIIndoorLoc,
#: docs/localization.md "Devices").
SLOPE = False
#: Device models that are not a model (no transform; their readings still pool).
UNKNOWN_MODELS = frozenset({"", "unknown"})
#: Part of the ETag: documents computed with other parameters are other documents.
PARAMS_TAG = f"p{MIN_PAIRS}{'s' if SLOPE else 'o'}"

_Q_ACCEPTED = (
    select(BindRow.space_id, DeviceRow.model, BindFeatureRow.mean, BindFeatureRow.counts)
    .join(DeviceRow, DeviceRow.id == BindRow.device_id)
    .join(BindFeatureRow, BindFeatureRow.bind_id == BindRow.id)
    .where(
        BindRow.building_id == bindparam("bid"),
        BindRow.status == "accepted",
        BindRow.space_id.is_not(None),
    )
)


def etag(building: BuildingRow, version: int) -> str:
    return f'"cal-{building.id}-{version}-{PARAMS_TAG}"'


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
    space_code: dict[int, int] = {}
    ap_code: dict[str, int] = {}
    model_code: dict[str, int] = {}
    loc: list[int] = []
    ap: list[int] = []
    mod: list[int] = []
    val: list[float] = []
    cnt: list[float] = []
    binds_of: dict[str, int] = {}
    for space_id, model, mean, counts in rows:
        s = space_code.setdefault(space_id, len(space_code))
        m = model_code.setdefault(model or "unknown", len(model_code))
        binds_of[model or "unknown"] = binds_of.get(model or "unknown", 0) + 1
        for bssid, v in (mean or {}).items():
            c = counts.get(bssid) if counts else None
            n = float(sum(c[1:])) if c else 1.0
            if n <= 0:
                continue
            loc.append(s)
            ap.append(ap_code.setdefault(bssid, len(ap_code)))
            mod.append(m)
            val.append(float(v) * n)
            cnt.append(n)
    shape = (len(space_code), len(ap_code))
    names = list(model_code)
    models: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    pool_sum, pool_cnt = np.zeros(shape), np.zeros(shape)
    if val:
        li, ai, mi = np.asarray(loc), np.asarray(ap), np.asarray(mod)
        vs, cs = np.asarray(val), np.asarray(cnt)
        np.add.at(pool_sum, (li, ai), vs)
        np.add.at(pool_cnt, (li, ai), cs)
        for j, name in enumerate(names):
            if name in UNKNOWN_MODELS:
                continue
            sel = mi == j
            ms, mc = np.zeros(shape), np.zeros(shape)
            np.add.at(ms, (li[sel], ai[sel]), vs[sel])
            np.add.at(mc, (li[sel], ai[sel]), cs[sel])
            models[name] = (ms, mc)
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
        "n_binds": len(rows),
        "models": out_models,
    }


class CalibrationCache:
    """Computed documents by ``(building id, version)``, the ``max_entries`` most recent
    (thread-safe: sync endpoints run in a thread pool)."""

    def __init__(self, max_entries: int = 64) -> None:
        self.max_entries = max_entries
        self._docs: OrderedDict[tuple[int, int], dict[str, Any]] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: tuple[int, int]) -> dict[str, Any] | None:
        with self._lock:
            doc = self._docs.get(key)
            if doc is not None:
                self._docs.move_to_end(key)
            return doc

    def put(self, key: tuple[int, int], doc: dict[str, Any]) -> None:
        with self._lock:
            self._docs[key] = doc
            self._docs.move_to_end(key)
            while len(self._docs) > self.max_entries:
                self._docs.popitem(last=False)

    def __len__(self) -> int:
        return len(self._docs)


def building_version(session: Session, *, building: BuildingRow) -> int:
    """The building's fingerprint version (what the calibration document is keyed on)."""
    return scope_version(session, building=building, floor=None)


def building_calibration(
    session: Session, *, building: BuildingRow, version: int, cache: CalibrationCache | None
) -> dict[str, Any]:
    """The document at ``version``: from ``cache`` or computed (and cached)."""
    key = (building.id, version)
    doc = cache.get(key) if cache is not None else None
    if doc is None:
        doc = compute_calibration(session, building=building, version=version)
        if cache is not None:
            cache.put(key, doc)
    return doc
