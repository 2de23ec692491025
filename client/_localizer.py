"""On-device localization: ``oil.localize`` over the cached fingerprints, no network.

:class:`DeviceLocalizer` compiles OIL's best measured localizer (``method="oil"``:
:class:`oil.localize.HybridLocalizer`, the default of ``oil eval uji``; with only the
fingerprints on the device, as here, it is the hierarchical naive Bayes exactly), or the
thesis's :class:`oil.localize.NaiveBayesLocalizer` (``method="thesis"``, Eq. 2.4), from every
fingerprint scope in the :class:`~client._cache.FingerprintCache` (recompiling only when
the cache changed), localizes a scan, and attaches the uncertainty region of the best
space from the cached coverage of its floor (§3.1.1: the bound space's Voronoi cell, its
n(b) unbound spaces and radius r(b), Eq. 3.1).

Space ids inside the compiled database are ``"<building>/<space>"`` so that several
buildings can be held at once; results report building and space separately.

Device calibration (thesis §4.4.1, Eq. 4.4): before localizing, the scan's RSSI is mapped
onto the fingerprints' scale with this device model's transform from the cached
``calibration`` document of the building the scan is in (the building whose fingerprints
hold most of the scan's access points; server/services/calibration.py). ``calibration=``
overrides it: an explicit :class:`~client.RSSITransform`, or ``None`` for raw RSSI.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from client._cache import FingerprintCache
from client._models import Calibration, RSSITransform
from oil.fingerprint.wire import FORMAT, FORMAT_VERSION, from_wire
from oil.localize import HybridLocalizer, Localization, NaiveBayesLocalizer

#: ``method`` names: OIL's best measured localizer, and the thesis's naive Bayes.
METHODS = ("oil", "thesis")

#: ``calibration=`` values: the cached transform of the scan's building, an explicit
#: transform, or ``None`` (off: raw RSSI).
CalibrationChoice = RSSITransform | Literal["auto"] | None

SEP = "/"


@dataclass(frozen=True, slots=True)
class UncertaintyRegion:
    """The Voronoi cell of a bound space: its site, n(b), r(b) and the unbound members."""

    site: str
    centroid: tuple[float, float]
    n: int
    r: float
    unbound: tuple[str, ...]
    coverage_version: int


@dataclass(frozen=True, slots=True)
class LocalizeResult:
    """One on-device location estimate."""

    building: str | None
    floor: str | None
    space: str | None
    probability: float
    position: tuple[float, float] | None
    unknown: bool
    reason: str | None
    top_k: tuple[tuple[str, str, float], ...]  #: (building, space, posterior)
    region: UncertaintyRegion | None
    localization: Localization = field(repr=False)
    #: The transform applied to the scan's RSSI: None when calibration is off or no
    #: calibration of the scan's building is cached; the identity with ``calibrated``
    #: False when the server could not calibrate this device model.
    calibration: RSSITransform | None = None


def split_id(sid: str) -> tuple[str, str]:
    b, _, s = sid.partition(SEP)
    return b, s


def scan_mapping(scan: Any) -> dict[str, float]:
    """``{bssid: rssi}`` (lower-case BSSIDs) from a mapping or a ``client.Scan``."""
    if isinstance(scan, Mapping):
        items = scan.items()
    else:
        items = ((r.bssid, r.rssi) for r in scan.readings)
    out: dict[str, float] = {}
    for b, v in items:
        out[str(b).lower()] = float(v)
    return out


def combined_document(cache: FingerprintCache) -> dict[str, Any]:
    """One wire snapshot of every cached fingerprint scope, ids namespaced by building."""
    spaces: dict[str, dict[str, Any]] = {}
    version = 0
    grid = None
    for e in cache.entries("fingerprints"):
        doc = e.doc
        grid = grid or doc.get("grid")
        version = max(version, int(doc.get("version", 0)))
        for s in doc.get("spaces", []):
            sid = f"{e.building}{SEP}{s['id']}"
            if sid not in spaces or spaces[sid]["version"] < s["version"]:
                spaces[sid] = {**s, "id": sid, "building": e.building}
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "version": version,
        "since": 0,
        "grid": grid or {"lo": -110, "hi": 0},
        "encoding": "counts",
        "spaces": [spaces[k] for k in sorted(spaces)],
        "removed": [],
    }


class DeviceLocalizer:
    """Localize scans on the device from the cache.

    Parameters
    ----------
    cache : FingerprintCache
    method : {"oil", "thesis"}, default="oil"
        ``"oil"``: :class:`~oil.localize.HybridLocalizer` with its defaults (OIL's best
        measured method; fitted on fingerprints alone it is the hierarchical naive Bayes:
        floor first, then spaces on that floor). ``"thesis"``:
        :class:`~oil.localize.NaiveBayesLocalizer` (signal-strength naive Bayes, Eq. 2.4,
        default KDE estimator), as the thesis defines it.
    localizer : optional
        An unfitted localizer to use instead (any with ``fit(db)`` and
        ``localize(scan, prior=...)``); copied before every fit. Overrides ``method``.
    device_model : str, default="unknown"
        This device's model, as sent with its scans and binds: it selects the transform in
        the cached calibration documents.
    calibration : RSSITransform, "auto" or None, default="auto"
        ``"auto"``: the cached transform of ``device_model`` in the scan's building
        (identity when none is cached or the server could not calibrate the model);
        an :class:`~client.RSSITransform`: always that one; ``None``: no calibration.
    """

    def __init__(
        self,
        cache: FingerprintCache,
        *,
        method: Literal["oil", "thesis"] = "oil",
        localizer: Any | None = None,
        device_model: str = "unknown",
        calibration: CalibrationChoice = "auto",
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        _check_choice(calibration)
        self.cache = cache
        self.method = method
        self.localizer = localizer
        self.device_model = device_model
        self.calibration = calibration
        self._generation = -1
        self._fitted: Any | None = None
        self._ap_building: dict[str, str] = {}
        self._calibrations: dict[str, Calibration] = {}

    def _unfitted(self) -> Any:
        if self.localizer is not None:
            return copy.deepcopy(self.localizer)
        return HybridLocalizer() if self.method == "oil" else NaiveBayesLocalizer()

    def _model(self) -> Any | None:
        if self._generation != self.cache.generation or self._fitted is None:
            doc = combined_document(self.cache)
            self._generation = self.cache.generation
            if not doc["spaces"]:
                self._fitted = None
            else:
                self._fitted = self._unfitted().fit(from_wire(doc))
            self._ap_building = {a: s["building"] for s in doc["spaces"] for a in s["aps"]}
            self._calibrations = {
                e.building: Calibration.from_json(e.doc) for e in self.cache.entries("calibration")
            }
        return self._fitted

    def transform_for(self, scan: Mapping[str, float]) -> RSSITransform | None:
        """The ``"auto"`` transform of ``scan``: ``device_model``'s in the cached calibration
        of the building holding most of the scan's APs (None if that building has none)."""
        self._model()
        votes: dict[str, int] = {}
        for a in scan:
            b = self._ap_building.get(a)
            if b is not None:
                votes[b] = votes.get(b, 0) + 1
        if not votes:
            return None
        cal = self._calibrations.get(max(votes, key=lambda b: (votes[b], b)))
        return None if cal is None else cal.for_model(self.device_model)

    def _resolve(
        self, scan: Mapping[str, float], choice: CalibrationChoice
    ) -> RSSITransform | None:
        if choice is None or isinstance(choice, RSSITransform):
            return choice
        return self.transform_for(scan)

    def region(self, building: str, floor: str | None, space: str) -> UncertaintyRegion | None:
        """The cached Voronoi cell of ``space`` (None if its floor's coverage is not held)."""
        if floor is None:
            return None
        e = self.cache.get("coverage", building, floor)
        if e is None:
            return None
        site = (e.doc.get("site_of") or {}).get(space, space)
        for c in e.doc.get("cells", []):
            if c["site"] == site:
                return UncertaintyRegion(
                    site=c["site"],
                    centroid=(float(c["centroid"][0]), float(c["centroid"][1])),
                    n=int(c["n"]),
                    r=float(c["r"]),
                    unbound=tuple(c.get("unbound", ())),
                    coverage_version=e.version,
                )
        return None

    def localize(
        self,
        scan: Any,
        *,
        prior: Mapping[str, float] | None = None,
        calibration: CalibrationChoice | Literal["default"] = "default",
    ) -> LocalizeResult:
        """Localize ``scan`` (``{bssid: dBm}`` or a ``client.Scan``) with no network.

        ``calibration`` overrides this localizer's setting for one call (see the class)."""
        model = self._model()
        m = scan_mapping(scan)
        choice = self.calibration if calibration == "default" else calibration
        _check_choice(choice)
        tf = self._resolve(m, choice) if model is not None else None
        if tf is not None and not tf.is_identity:
            m = {a: tf.apply(v) for a, v in m.items()}  # Eq. 4.4
        if model is None:
            loc = Localization(
                (), _empty(), None, (), None, True, "no_fingerprints", float("-inf"), 0
            )
            return LocalizeResult(None, None, None, 0.0, None, True, loc.reason, (), None, loc)
        loc = model.localize(m, prior=prior)
        top = tuple((*split_id(s), p) for s, p in loc.top_k)
        if loc.best is None:
            return LocalizeResult(None, None, None, 0.0, None, True, loc.reason, top, None, loc, tf)
        b, s = split_id(loc.best)
        return LocalizeResult(
            building=b,
            floor=loc.floor,
            space=s,
            probability=loc.probability(loc.best),
            position=loc.position,
            unknown=loc.unknown,
            reason=loc.reason,
            top_k=top,
            region=self.region(b, loc.floor, s),
            localization=loc,
            calibration=tf,
        )


def _check_choice(choice: Any) -> None:
    if not (choice is None or choice == "auto" or isinstance(choice, RSSITransform)):
        raise ValueError(f"calibration must be 'auto', None or an RSSITransform, got {choice!r}")


def _empty() -> Any:
    import numpy as np

    return np.zeros(0)
