"""The on-device half of :class:`client.OilClient`: cached, versioned downloads
(fingerprints, route networks, coverage, device calibration), prefetch, localization and
prompting.

Every download is conditional: the cached ETag goes out as ``If-None-Match`` (304: the
cache is current) and fingerprints ask only for changes ``since`` the cached version.
When the network is down each method answers from the cache (and raises
:class:`~client.TransportError` only if nothing is cached). ``localize`` never touches
the network.

Calibration: :meth:`DeviceMixin.calibration` downloads a building's per-device-model RSSI
transforms (Eq. 4.4, learned by the server from binds where models overlap);
:meth:`DeviceMixin.prefetch` refreshes them for the buildings it prefetches, and
:meth:`DeviceMixin.localize` applies this device's (``device_model``) to the scan first,
unless told otherwise (``calibration=`` an explicit :class:`~client.RSSITransform`, or
``None``; :attr:`DeviceMixin.calibration_mode` sets the default).

The cache lives in ``OIL_CACHE_DIR`` (default ``~/.cache/oil/<server>``) unless
:meth:`DeviceMixin.use_cache` is given another directory or cache.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any, Literal
from urllib.parse import quote

import httpx

from client._cache import FingerprintCache
from client._exceptions import TransportError, error_for
from client._localizer import CalibrationChoice, DeviceLocalizer, LocalizeResult, scan_mapping
from client._models import Calibration
from client._prefetch import PrefetchReport, prefetch
from client._prompting import DevicePrompter


def _seg(name: str) -> str:
    return quote(name, safe="")


class DeviceMixin:
    """Methods :class:`client.OilClient` gets for the on-device work (see module doc)."""

    base_url: str
    max_retries: int
    device_model: str
    _http: httpx.Client
    #: Default ``calibration`` of :meth:`localize`: ``"auto"`` (the cached transform of
    #: ``device_model`` in the scan's building), an explicit transform, or None (off).
    calibration_mode: CalibrationChoice = "auto"

    # -- cache ----------------------------------------------------------------------------
    def use_cache(self, cache: FingerprintCache | str | Path, **kwargs: Any) -> FingerprintCache:
        """Use ``cache`` (or a cache in that directory) from now on."""
        self._oil_cache = (
            cache if isinstance(cache, FingerprintCache) else FingerprintCache(cache, **kwargs)
        )
        self._oil_localizer = DeviceLocalizer(
            self._oil_cache, device_model=self.device_model, calibration=self.calibration_mode
        )
        return self._oil_cache

    @property
    def cache(self) -> FingerprintCache:
        """The on-disk cache (created on first use)."""
        c = getattr(self, "_oil_cache", None)
        if c is None:
            root = os.environ.get("OIL_CACHE_DIR") or str(Path.home() / ".cache" / "oil")
            key = hashlib.sha1(self.base_url.encode()).hexdigest()[:12]
            c = self.use_cache(Path(root) / key)
        return c

    @property
    def device_localizer(self) -> DeviceLocalizer:
        self.cache  # noqa: B018 - creates the localizer with the cache
        loc = self._oil_localizer
        loc.device_model, loc.calibration = self.device_model, self.calibration_mode
        return loc

    @property
    def prompter(self) -> DevicePrompter:
        """This user's prompting state (Algorithm 1 on every :meth:`localize` result)."""
        p = getattr(self, "_oil_prompter", None)
        if p is None:
            p = self._oil_prompter = DevicePrompter()
        return p

    # -- conditional GET ------------------------------------------------------------------
    def _get_cached(
        self, url: str, *, params: Any = None, etag: str | None = None
    ) -> httpx.Response | None:
        """GET with ``If-None-Match``; None on 304. Raises the SDK's exceptions."""
        headers = {"If-None-Match": etag} if etag else {}
        attempt = 0
        while True:
            try:
                r = self._http.get(url, params=params, headers=headers)
            except httpx.TransportError as exc:
                if attempt < self.max_retries:
                    attempt += 1
                    continue
                raise TransportError(f"GET {url}: {exc}", request=exc.request) from exc
            if r.status_code == 304:
                return None
            if r.is_success:
                return r
            err = error_for(r)
            if r.status_code >= 500 and attempt < self.max_retries:
                attempt += 1
                continue
            raise err

    def _revalidate(self, url: str, cur: Any, *, params: Any = None) -> httpx.Response | None:
        """A fresh response for the cached entry ``cur``; None when the cache stands (304, or
        offline with something cached). Offline with nothing cached raises TransportError."""
        try:
            return self._get_cached(url, params=params, etag=cur.etag if cur else None)
        except TransportError:
            if cur is None:
                raise
            return None

    # -- downloads ------------------------------------------------------------------------
    def fingerprints(self, building: str, floor: str | None = None) -> dict[str, Any]:
        """The fingerprints of a building (or one floor) as a full wire snapshot, brought
        up to date with a ``since`` delta; from the cache alone when offline."""
        cache = self.cache
        cur = cache.get("fingerprints", building, floor)
        params: dict[str, Any] = {"building": building}
        if floor is not None:
            params["floor"] = floor
        if cur is not None:
            params["since"] = cur.version
        r = self._revalidate("/v1/fingerprints", cur, params=params)
        if r is None:
            assert cur is not None
            return cur.doc
        entry = cache.apply_fingerprints(building, floor, r.json(), etag=r.headers.get("ETag"))
        return entry.doc

    def _document(self, kind: str, url: str, building: str, floor: str | None) -> dict[str, Any]:
        cache = self.cache
        cur = cache.get(kind, building, floor)
        r = self._revalidate(url, cur)
        if r is None:
            assert cur is not None
            return cur.doc
        doc = r.json()
        version = (doc.get("properties") or {}).get("plan_version") if kind == "routes" else None
        version = doc.get("version", 0) if version is None else version
        cache.put(kind, building, floor, doc, version=int(version), etag=r.headers.get("ETag"))
        return doc

    def routes(self, building: str) -> dict[str, Any]:
        """The building's route network (GeoJSON nodes + edges), cached by plan version."""
        return self._document("routes", f"/v1/buildings/{_seg(building)}/routes", building, None)

    def coverage(self, building: str, floor: str) -> dict[str, Any]:
        """The floor's Voronoi coverage (cells, n(b), r(b)), cached by version."""
        url = f"/v1/buildings/{_seg(building)}/floors/{_seg(floor)}/coverage"
        return self._document("coverage", url, building, floor)

    def calibration(self, building: str) -> Calibration:
        """The building's per-device-model RSSI transforms (cached by version, ETag
        revalidated; from the cache alone when offline)."""
        url = f"/v1/buildings/{_seg(building)}/calibration"
        return Calibration.from_json(self._document("calibration", url, building, None))

    # -- on the device --------------------------------------------------------------------
    def prefetch(self, scan: Any, **kwargs: Any) -> PrefetchReport:
        """§2.3.1: fetch fingerprints (and coverage) of the floors hearing ``scan``'s APs,
        and the calibration of their buildings."""
        report = prefetch(self, scan_mapping(scan), **kwargs)  # type: ignore[arg-type]
        if not report.offline:
            for b in dict.fromkeys(b for b, _ in report.floors):
                try:
                    self.calibration(b)
                    self.cache.touch("calibration", b, relevant=True)
                except TransportError:
                    report.offline = True
                    break
        return report

    def localize(
        self,
        scan: Any,
        *,
        prior: Any = None,
        calibration: CalibrationChoice | Literal["default"] = "default",
    ) -> LocalizeResult:
        """Localize ``scan`` on the device from the cache (no network), with the
        uncertainty region of the best space. ``calibration``: ``"auto"``, an
        :class:`~client.RSSITransform` or None for this call (default:
        :attr:`calibration_mode`)."""
        return self.device_localizer.localize(scan, prior=prior, calibration=calibration)

    def prompt(self, result: LocalizeResult) -> Any:
        """Run Algorithm 1 on a localize result: a ``Prompt`` to show, or None."""
        return self.prompter.observe(result)
