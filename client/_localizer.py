"""On-device localization: ``oil.localize`` over cached fingerprints, no network.

:class:`DeviceLocalizer` fits OIL's best measured localizer (``method="oil"``:
:class:`oil.localize.HybridLocalizer`, the default of ``oil eval uji``; with only the
fingerprints on the device, as here, it is the hierarchical naive Bayes exactly), or the
thesis's :class:`oil.localize.NaiveBayesLocalizer` (``method="thesis"``, Eq. 2.4), on the
fingerprint scopes it is given, and localizes a scan.

Space ids inside the fitted database are ``"<building>/<space>"`` so that several
buildings can be held at once; results report building and space separately.

Device calibration (thesis §4.4.1, Eq. 4.4): before localizing, the scan's RSSI is mapped
onto the fingerprints' scale with this device model's transform from the calibration of
the building the scan is in (the building whose fingerprints hold most of the scan's
access points). ``calibration=`` overrides it: an explicit :class:`~client.RSSITransform`,
or ``None`` for raw RSSI.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, Protocol, Self

from client._models import Calibration, FingerprintSet, RSSITransform, Scan, UncertaintyRegion

if TYPE_CHECKING:  # numpy, scipy and oil.localize load on the first fit (a fast import)
    from oil.fingerprint.database import FingerprintDB
    from oil.localize import Localization

#: ``method`` names: OIL's best measured localizer, and the thesis's naive Bayes.
METHODS = ("oil", "thesis")

#: ``calibration=`` values: the transform of the scan's building, an explicit transform,
#: or ``None`` (off: raw RSSI).
CalibrationChoice = RSSITransform | Literal["auto"] | None

#: A scan to localize: ``{bssid: dBm}`` or a :class:`~client.Scan`.
ScanInput = Scan | Mapping[str, float]

SEP = "/"


class Localizer(Protocol):
    """What :class:`DeviceLocalizer` needs of a localizer (``oil.localize``'s have it)."""

    def fit(self, fingerprints: FingerprintDB) -> Self: ...

    def localize(
        self, scan: Mapping[str, float], *, prior: Mapping[str, float] | None = None
    ) -> Localization: ...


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
    #: calibration of the scan's building is held; the identity with ``calibrated``
    #: False when the server could not calibrate this device model.
    calibration: RSSITransform | None = None


def split_id(sid: str) -> tuple[str, str]:
    b, _, s = sid.partition(SEP)
    return b, s


def scan_mapping(scan: ScanInput) -> dict[str, float]:
    """``{bssid: rssi}`` (lower-case BSSIDs) from a mapping or a :class:`~client.Scan`."""
    if isinstance(scan, Scan):
        return {r.bssid.lower(): float(r.rssi) for r in scan.readings}
    return {str(b).lower(): float(v) for b, v in scan.items()}


def combined_document(scopes: Iterable[tuple[str, FingerprintSet]]) -> dict[str, object]:
    """One wire snapshot of fingerprint scopes ``(building, set)``, ids namespaced by
    building (a space held by two scopes: the newer version wins)."""
    spaces: dict[str, dict[str, object]] = {}
    versions: dict[str, int] = {}
    version = 0
    grid: tuple[int, int] | None = None
    for building, fs in scopes:
        grid = grid or fs.grid
        version = max(version, fs.version)
        for s in fs.spaces:
            sid = f"{building}{SEP}{s.id}"
            if versions.get(sid, -1) < s.version:
                versions[sid] = s.version
                spaces[sid] = {**s.to_json(), "id": sid, "building": building}
    doc = FingerprintSet(version=version, since=0, grid=grid or (-110, 0), spaces=()).to_json()
    doc["spaces"] = [spaces[k] for k in sorted(spaces)]
    return doc


def _check_choice(choice: object) -> None:
    if not (choice is None or choice == "auto" or isinstance(choice, RSSITransform)):
        raise ValueError(f"calibration must be 'auto', None or an RSSITransform, got {choice!r}")


class DeviceLocalizer:
    """Localize scans on the device from fingerprint scopes (scikit-learn habits: the
    parameters here, learned state after :meth:`fit` in attributes ending in ``_``).

    Parameters
    ----------
    method : {"oil", "thesis"}, default="oil"
        ``"oil"``: :class:`~oil.localize.HybridLocalizer` with its defaults (OIL's best
        measured method; fitted on fingerprints alone it is the hierarchical naive Bayes:
        floor first, then spaces on that floor). ``"thesis"``:
        :class:`~oil.localize.NaiveBayesLocalizer` (signal-strength naive Bayes, Eq. 2.4,
        default KDE estimator), as the thesis defines it.
    localizer : Localizer, optional
        An unfitted localizer to use instead; copied before every fit. Overrides ``method``.
    device_model : str, default="unknown"
        This device's model: it selects the transform in the calibration documents.
    calibration : RSSITransform, "auto" or None, default="auto"
        ``"auto"``: the transform of ``device_model`` in the scan's building (identity when
        none is held or the server could not calibrate the model); an
        :class:`~client.RSSITransform`: always that one; ``None``: no calibration.
    """

    def __init__(
        self,
        *,
        method: Literal["oil", "thesis"] = "oil",
        localizer: Localizer | None = None,
        device_model: str = "unknown",
        calibration: CalibrationChoice = "auto",
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        _check_choice(calibration)
        self.method = method
        self.localizer = localizer
        self.device_model = device_model
        self.calibration = calibration
        self.model_: Localizer | None = None
        self.ap_building_: dict[str, str] = {}
        self.calibrations_: dict[str, Calibration] = {}

    def _unfitted(self) -> Localizer:
        from oil.localize import HybridLocalizer, NaiveBayesLocalizer

        if self.localizer is not None:
            return copy.deepcopy(self.localizer)
        return HybridLocalizer() if self.method == "oil" else NaiveBayesLocalizer()

    def fit(
        self,
        scopes: Iterable[tuple[str, FingerprintSet]],
        *,
        calibrations: Mapping[str, Calibration] | None = None,
    ) -> Self:
        """Fit on fingerprint scopes ``(building, snapshot)``; ``calibrations`` by building."""
        from oil.fingerprint.wire import from_wire

        doc = combined_document(scopes)
        spaces = doc["spaces"]
        assert isinstance(spaces, list)
        self.model_ = self._unfitted().fit(from_wire(doc)) if spaces else None
        self.ap_building_ = {a: str(s["building"]) for s in spaces for a in s["aps"]}
        self.calibrations_ = dict(calibrations or {})
        return self

    def set_calibrations(self, calibrations: Mapping[str, Calibration]) -> None:
        """Replace the calibration documents (no refit: they act on the scan only)."""
        self.calibrations_ = dict(calibrations)

    def transform_for(self, scan: Mapping[str, float]) -> RSSITransform | None:
        """The ``"auto"`` transform of ``scan``: ``device_model``'s in the calibration of
        the building holding most of the scan's APs (None if that building has none)."""
        votes: dict[str, int] = {}
        for a in scan:
            b = self.ap_building_.get(a)
            if b is not None:
                votes[b] = votes.get(b, 0) + 1
        if not votes:
            return None
        cal = self.calibrations_.get(max(votes, key=lambda b: (votes[b], b)))
        return None if cal is None else cal.for_model(self.device_model)

    def localize(
        self,
        scan: ScanInput,
        *,
        prior: Mapping[str, float] | None = None,
        calibration: CalibrationChoice | Literal["default"] = "default",
    ) -> LocalizeResult:
        """Localize ``scan`` with no network (``region`` is left None: the device adds it).

        ``calibration`` overrides this localizer's setting for one call (see the class)."""
        m = scan_mapping(scan)
        choice = self.calibration if calibration == "default" else calibration
        _check_choice(choice)
        if self.model_ is None:
            import numpy as np

            from oil.localize import Localization

            loc = Localization(
                (), np.zeros(0), None, (), None, True, "no_fingerprints", float("-inf"), 0
            )
            return LocalizeResult(None, None, None, 0.0, None, True, loc.reason, (), None, loc)
        tf = choice if choice is None or isinstance(choice, RSSITransform) else None
        if choice == "auto":
            tf = self.transform_for(m)
        if tf is not None and not tf.is_identity:
            m = {a: tf.apply(v) for a, v in m.items()}  # Eq. 4.4
        loc = self.model_.localize(m, prior=prior)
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
            region=None,
            localization=loc,
            calibration=tf,
        )
