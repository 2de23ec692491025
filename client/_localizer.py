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
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from client._cache import FingerprintCache
from oil.fingerprint.wire import FORMAT, FORMAT_VERSION, from_wire
from oil.localize import HybridLocalizer, Localization, NaiveBayesLocalizer

#: ``method`` names: OIL's best measured localizer, and the thesis's naive Bayes.
METHODS = ("oil", "thesis")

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
    """

    def __init__(
        self,
        cache: FingerprintCache,
        *,
        method: Literal["oil", "thesis"] = "oil",
        localizer: Any | None = None,
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        self.cache = cache
        self.method = method
        self.localizer = localizer
        self._generation = -1
        self._fitted: Any | None = None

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
        return self._fitted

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

    def localize(self, scan: Any, *, prior: Mapping[str, float] | None = None) -> LocalizeResult:
        """Localize ``scan`` (``{bssid: dBm}`` or a ``client.Scan``) with no network."""
        model = self._model()
        m = scan_mapping(scan)
        if model is None:
            loc = Localization(
                (), _empty(), None, (), None, True, "no_fingerprints", float("-inf"), 0
            )
            return LocalizeResult(None, None, None, 0.0, None, True, loc.reason, (), None, loc)
        loc = model.localize(m, prior=prior)
        top = tuple((*split_id(s), p) for s, p in loc.top_k)
        if loc.best is None:
            return LocalizeResult(None, None, None, 0.0, None, True, loc.reason, top, None, loc)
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
        )


def _empty() -> Any:
    import numpy as np

    return np.zeros(0)
