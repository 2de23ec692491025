"""On-device localization: ``oil.localize`` over cached fingerprints, no network.

:class:`DeviceLocalizer` fits the localizer that :func:`oil.localize.defaults.make_localizer`
configures for its ``method`` — the same factory ``oil eval uji`` uses in process, so the
device runs the same code with the same parameters: ``"oil"`` (the default,
:class:`oil.localize.HybridLocalizer`: naive Bayes fused with a k-NN over reference scans;
with the fingerprints alone it is the hierarchical naive Bayes exactly) or ``"thesis"``
(:class:`oil.localize.NaiveBayesLocalizer`, Eq. 2.4) — on the fingerprint scopes it is
given, with the reference scans (``GET /v1/fingerprints/scans``) when it is given them,
and localizes a scan. A reference scan's position is its space's centroid.

Space ids inside the fitted database are ``"<building>/<space>"`` so that several
buildings can be held at once; results report building and space separately.

Device calibration (thesis §4.4.1, Eq. 4.4): before localizing, the scan's RSSI is mapped
onto the fingerprints' scale with this device model's transform from the calibration of
the building the scan is in (the building whose fingerprints hold most of the scan's
access points). ``calibration=`` overrides it: an explicit :class:`~client.RSSITransform`,
or ``None`` for raw RSSI. The reference scans are on the fingerprints' scale already (the
server pools every model's raw readings into both).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, Protocol, Self

from client._models import (
    Calibration,
    FingerprintSet,
    ReferenceScanSet,
    RSSITransform,
    Scan,
    UncertaintyRegion,
)

if TYPE_CHECKING:  # numpy, scipy and oil.localize load on the first fit (a fast import)
    from oil.fingerprint.database import FingerprintDB
    from oil.localize import Localization, ReferenceScans
    from oil.localize.radius_scale import DeviceRadiusScale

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
    """One on-device location estimate.

    Parameters
    ----------
    building, floor, space : str or None
        The best space and where it is (None when nothing could be localized).
    probability : float
        The best space's posterior.
    position : tuple of float or None
        The estimated ``(x, y)`` (m).
    unknown : bool
        The localizer declined to name a space (``reason`` says why).
    reason : str or None
        Why the estimate is unknown, if it is.
    top_k : tuple of (str, str, float)
        The most probable ``(building, space, posterior)``, best first.
    region : UncertaintyRegion or None
        The best space's uncertainty region (:class:`~client.OilDevice` adds it).
    localization : oil.localize.Localization
        The localizer's full answer.
    calibration : RSSITransform or None, default=None
        The transform applied to the scan's RSSI.
    radius_shifts : mapping of float to float, default={}
        The device's own radius shift per level at the time of the estimate
        (:class:`~oil.localize.radius_scale.DeviceRadiusScale`, learned from its binds);
        :meth:`radius` applies it. Empty: the population radius.

    Examples
    --------
    >>> from client._models import FingerprintSpace
    >>> a = FingerprintSpace("A", 1, 5, {"aa": (50, 5), "bb": (20, 5)}, (0.0, 0.0), floor="9")
    >>> b = FingerprintSpace("B", 1, 5, {"aa": (20, 5), "bb": (50, 5)}, (10.0, 0.0), floor="9")
    >>> fs = FingerprintSet(1, 0, (-110, 0), (a, b))
    >>> r = DeviceLocalizer(method="thesis").fit([("32", fs)]).localize({"aa": -60, "bb": -90})
    >>> r.building, r.floor, r.space, r.unknown, [s for _, s, _ in r.top_k]
    ('32', '9', 'A', False, ['A', 'B'])
    """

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
    #: ``log(1 + radius)`` shift per level learned from this device's binds (see above).
    radius_shifts: Mapping[float, float] = field(default_factory=dict)

    def radius(self, level: float = 0.68) -> float | None:
        """The uncertainty radius (m) at ``level`` (0.68 or 0.95) for *this device*: the
        population radius of :meth:`oil.localize.Localization.radius` (the same for every
        device) scaled by the device's own shift, learned from its binds
        (``expm1(log1p(r) + shift)``; no shift before any bind). None without a position.

        Parameters
        ----------
        level : float, default=0.68
            Probability that the true position is inside.

        Returns
        -------
        float or None
            The radius in metres.

        Examples
        --------
        >>> import math
        >>> from dataclasses import replace
        >>> import numpy as np
        >>> from oil.localize import Localization
        >>> loc = Localization((), np.zeros(0), None, (), (0.0, 0.0), False, None, 1.0, 3,
        ...                    spread=2.0)
        >>> r = LocalizeResult(None, None, None, 0.0, (0.0, 0.0), False, None, (), None, loc)
        >>> r2 = replace(r, radius_shifts={0.68: math.log(2.0)})
        >>> round(r2.radius() + 1, 3) == round(2 * (r.radius() + 1), 3)
        True
        """
        base = self.localization.radius(level)
        shift = self.radius_shifts.get(level, 0.0)
        if base is None or shift == 0.0:
            return base
        return max(math.expm1(math.log1p(max(base, 0.0)) + shift), 0.0)


def _radius_scale() -> DeviceRadiusScale:
    from oil.localize.radius_scale import DeviceRadiusScale

    return DeviceRadiusScale()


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


def combined_scans(
    sets: Iterable[tuple[str, ReferenceScanSet]],
    positions: Mapping[str, object],
) -> ReferenceScans | None:
    """The reference scans of several scopes ``(building, set)`` as one
    :class:`oil.localize.ReferenceScans`, ids namespaced by building, each scan at its
    space's position in ``positions`` (NaN where it has none: the k-NN drops it). A space
    held by two scopes is taken from the newer one. None when there are no scans."""
    import numpy as np

    from oil.localize import ReferenceScans

    held = [(b, rs) for b, rs in sets if len(rs)]
    owner: dict[str, tuple[int, int]] = {}
    for k, (b, rs) in enumerate(held):
        for sp in rs.spaces:
            sid = f"{b}{SEP}{sp}"
            owner[sid] = max(owner.get(sid, (-1, -1)), (rs.version, k))
    aps = sorted({a for _, rs in held for a in rs.aps})
    col = {a: j for j, a in enumerate(aps)}
    blocks, ids, pos = [], [], []
    for k, (b, rs) in enumerate(held):
        names = np.array([f"{b}{SEP}{sp}" for sp in rs.spaces], dtype=object)
        mine = np.array([owner[n][1] == k for n in names], dtype=bool)
        xy = np.array([_position(positions.get(n)) for n in names], dtype=float).reshape(-1, 2)
        space = np.asarray(rs.space, dtype=np.intp)
        ptr = np.asarray(rs.ptr, dtype=np.intp)
        x = np.full((len(rs), len(aps)), np.nan)
        row = np.repeat(np.arange(len(rs)), np.diff(ptr))
        cmap = np.array([col[a] for a in rs.aps], dtype=np.intp)
        x[row, cmap[np.asarray(rs.ap, dtype=np.intp)]] = rs.rssi
        keep = mine[space]
        blocks.append(x[keep])
        ids.append(names[space[keep]])
        pos.append(xy[space[keep]])
    if not held or not sum(len(i) for i in ids):
        return None
    return ReferenceScans(
        np.concatenate(blocks), tuple(aps), np.concatenate(pos), np.concatenate(ids).astype(str)
    )


def _position(p: object) -> tuple[float, float]:
    if isinstance(p, (list, tuple)) and len(p) == 2:
        return float(p[0]), float(p[1])
    return float("nan"), float("nan")


def _check_choice(choice: object) -> None:
    if not (choice is None or choice == "auto" or isinstance(choice, RSSITransform)):
        raise ValueError(f"calibration must be 'auto', None or an RSSITransform, got {choice!r}")


class DeviceLocalizer:
    """Localize scans on the device from fingerprint scopes (scikit-learn habits: the
    parameters here, learned state after :meth:`fit` in attributes ending in ``_``).

    Parameters
    ----------
    method : {"oil", "thesis"}, default="oil"
        The configuration of :func:`oil.localize.defaults.make_localizer` (the one
        ``oil eval uji`` runs in process). ``"oil"``: :class:`~oil.localize.HybridLocalizer`
        (OIL's best measured method: with reference scans, the floor and position fuse a
        k-NN over them; on fingerprints alone it is the hierarchical naive Bayes: floor
        first, then spaces on that floor). ``"thesis"``:
        :class:`~oil.localize.NaiveBayesLocalizer` (signal-strength naive Bayes, Eq. 2.4,
        KDE 4 dB), as the thesis defines it.
    localizer : Localizer, optional
        An unfitted localizer to use instead; copied before every fit. Overrides ``method``.
    device_model : str, default="unknown"
        This device's model: it selects the transform in the calibration documents.
    calibration : RSSITransform, "auto" or None, default="auto"
        ``"auto"``: the transform of ``device_model`` in the scan's building (identity when
        none is held or the server could not calibrate the model); an
        :class:`~client.RSSITransform`: always that one; ``None``: no calibration.

    Examples
    --------
    >>> from client._models import FingerprintSpace
    >>> a = FingerprintSpace("A", 1, 5, {"aa": (50, 5), "bb": (20, 5)}, (0.0, 0.0), floor="9")
    >>> b = FingerprintSpace("B", 1, 5, {"aa": (20, 5), "bb": (50, 5)}, (10.0, 0.0), floor="9")
    >>> cal = Calibration("32", 1, {"phone": RSSITransform(1.0, 30.0)})
    >>> loc = DeviceLocalizer(method="thesis", device_model="phone")
    >>> loc = loc.fit([("32", FingerprintSet(1, 0, (-110, 0), (a, b)))], calibrations={"32": cal})
    >>> r = loc.localize({"aa": -120, "bb": -90})  # read as -90 and -60 after calibration
    >>> r.space, r.calibration.alpha
    ('B', 30.0)
    >>> DeviceLocalizer().localize({"aa": -60}).reason  # nothing fitted yet
    'no_fingerprints'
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
        self.n_reference_scans_ = 0
        self.ap_building_: dict[str, str] = {}
        self.calibrations_: dict[str, Calibration] = {}
        #: This device's own radius scale, learned from its binds (:meth:`observe_bind`;
        #: None before the first); kept across refits (it is a property of the device, not
        #: of the fingerprints).
        self.radius_scale_: DeviceRadiusScale | None = None

    def observe_bind(self, result: LocalizeResult, building: str, space: str) -> float | None:
        """Learn from a bind: ``result`` is this device's localization just before it and
        ``(building, space)`` the bound space, whose position is the truth. Adds the error
        and ``result``'s population radii to :attr:`radius_scale_`; the error (m), or None
        when the space's position is not held or ``result`` has no position.

        Parameters
        ----------
        result : LocalizeResult
            The estimate made just before the bind.
        building, space : str
            The bound space.

        Returns
        -------
        float or None
            The 2-D distance from the estimate to the space's position.
        """
        fa = getattr(self.model_, "arrays_", None)
        if fa is None or result.position is None:
            return None
        try:
            row = fa.space_ids.index(f"{building}{SEP}{space}")
        except ValueError:
            return None
        x, y = (float(v) for v in fa.positions[row])
        if not (math.isfinite(x) and math.isfinite(y)):
            return None
        err = math.hypot(result.position[0] - x, result.position[1] - y)
        loc = result.localization
        if self.radius_scale_ is None:
            self.radius_scale_ = _radius_scale()
        self.radius_scale_.observe(err, {lv: loc.radius(lv) for lv in (0.68, 0.95)})
        return err

    def _radius_shifts(self) -> dict[float, float]:
        sc = self.radius_scale_
        return sc.shifts() if sc is not None and sc.n_binds else {}

    def _unfitted(self) -> Localizer:
        from oil.localize.defaults import make_localizer

        if self.localizer is not None:
            return copy.deepcopy(self.localizer)
        return make_localizer(self.method)  # the in-process evaluation's factory

    def fit(
        self,
        scopes: Iterable[tuple[str, FingerprintSet]],
        *,
        calibrations: Mapping[str, Calibration] | None = None,
        scans: Iterable[tuple[str, ReferenceScanSet]] = (),
    ) -> Self:
        """Fit on fingerprint scopes ``(building, snapshot)``; ``calibrations`` by building;
        ``scans``: reference-scan scopes ``(building, set)`` for a localizer that uses them
        (``method="oil"``; others ignore them)."""
        from oil.fingerprint.wire import from_wire
        from oil.localize import HybridLocalizer

        doc = combined_document(scopes)
        spaces = doc["spaces"]
        assert isinstance(spaces, list)
        self.model_ = None
        self.n_reference_scans_ = 0
        if spaces:
            model, db = self._unfitted(), from_wire(doc)
            refs = None
            if isinstance(model, HybridLocalizer):
                refs = combined_scans(scans, {str(s["id"]): s.get("position") for s in spaces})
            if refs is not None:
                assert isinstance(model, HybridLocalizer)
                self.model_ = model.fit(db, refs)
                self.n_reference_scans_ = len(refs.space_ids)
            else:
                self.model_ = model.fit(db)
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
            radius_shifts=self._radius_shifts(),
        )
