"""``OilClient``: the HTTP client of the OIL service (httpx, sync)."""

from __future__ import annotations

import json
import time
import uuid
from collections.abc import Iterable, Mapping, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any, Self
from urllib.parse import quote

import httpx

from client._device import DeviceMixin
from client._exceptions import APIError, ServerError, TransportError, error_for
from client._models import Bind, Building, Floor, ImportReport, Scan, Space, iso

ScanLike = Scan | Mapping[str, Any]


def _seg(name: str) -> str:
    return quote(name, safe="")


def _scan_json(s: ScanLike) -> dict[str, Any]:
    return s.to_json() if isinstance(s, Scan) else dict(s)


class OilClient(DeviceMixin):
    """A client of one OIL server, acting as one user (bearer ``token``) on one device.

    Parameters
    ----------
    base_url : str
        e.g. ``"http://127.0.0.1:8000"``.
    token : str
        An API token (``oil admin create-token``).
    transport : httpx.BaseTransport, optional
        e.g. ``httpx.MockTransport`` or the app's ASGI transport in tests.
    device_id : str, optional
        This device's stable id (default: a random UUID for this client object).
    device_model : str, default "unknown"
    timeout : float, default 10.0
        Seconds per request.
    max_retries : int, default 2
        Retries of an idempotent request (bind, reads) after a transport error or 5xx.
    """

    def __init__(
        self,
        *,
        base_url: str,
        token: str,
        transport: httpx.BaseTransport | None = None,
        device_id: str | None = None,
        device_model: str = "unknown",
        timeout: float = 10.0,
        max_retries: int = 2,
        backoff: float = 0.2,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self.device_id = device_id or str(uuid.uuid4())
        self.device_model = device_model
        self.max_retries = max_retries
        self.backoff = backoff
        self._http = httpx.Client(
            base_url=self.base_url,
            headers={"Authorization": f"Bearer {token}", "Accept": "application/json"},
            transport=transport,
            timeout=timeout,
        )

    # -- plumbing -------------------------------------------------------------------------

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _request(self, method: str, url: str, *, retries: int = 0, **kwargs: Any) -> httpx.Response:
        attempt = 0
        while True:
            try:
                response = self._http.request(method, url, **kwargs)
            except httpx.TransportError as exc:
                if attempt < retries:
                    attempt += 1
                    time.sleep(self.backoff * 2 ** (attempt - 1))
                    continue
                raise TransportError(f"{method} {url}: {exc}", request=exc.request) from exc
            if response.is_success:
                return response
            error = error_for(response)
            if isinstance(error, ServerError) and attempt < retries:
                attempt += 1
                time.sleep(self.backoff * 2 ** (attempt - 1))
                continue
            raise error

    @property
    def _device(self) -> dict[str, str]:
        return {"client_id": self.device_id, "model": self.device_model}

    # -- uploads --------------------------------------------------------------------------

    def upload_scans(self, scans: Iterable[ScanLike]) -> list[int]:
        """Upload a batch of this device's scans; the server's scan ids, in order."""
        body = {"device": self._device, "scans": [_scan_json(s) for s in scans]}
        return list(self._request("POST", "/v1/scans", json=body).json()["scan_ids"])

    def bind(
        self,
        space: str,
        start: datetime,
        end: datetime,
        scans: Sequence[ScanLike] | None = None,
        bind_id: uuid.UUID | str | None = None,
        *,
        building: str | None = None,
    ) -> Bind:
        """Bind "I am in ``space`` since ``start`` until ``end``".

        With ``scans`` the scans travel inline; without, the server links this device's
        uploaded scans in [start, end]. The bind id is generated here (or given), so a
        retry after a lost response is safe: the server answers with the first result.
        """
        bid = uuid.UUID(str(bind_id)) if bind_id is not None else uuid.uuid4()
        body: dict[str, Any] = {
            "id": str(bid),
            "space": space,
            "start": iso(start),
            "end": iso(end),
            "device": self._device,
        }
        if building is not None:
            body["building"] = building
        if scans is not None:
            body["scans"] = [_scan_json(s) for s in scans]
        r = self._request("POST", "/v1/binds", json=body, retries=self.max_retries)
        return Bind.from_json(r.json(), replayed=r.headers.get("Idempotent-Replayed") == "true")

    def get_bind(self, bind_id: uuid.UUID | str) -> Bind:
        r = self._request("GET", f"/v1/binds/{uuid.UUID(str(bind_id))}", retries=self.max_retries)
        return Bind.from_json(r.json())

    # -- reads ----------------------------------------------------------------------------

    def buildings(self) -> list[Building]:
        r = self._request("GET", "/v1/buildings", retries=self.max_retries)
        return [Building.from_json(b) for b in r.json()]

    def building(self, name: str) -> Building:
        r = self._request("GET", f"/v1/buildings/{_seg(name)}", retries=self.max_retries)
        return Building.from_json(r.json())

    def floors(self, building: str) -> list[Floor]:
        r = self._request("GET", f"/v1/buildings/{_seg(building)}/floors", retries=self.max_retries)
        return [Floor.from_json(f) for f in r.json()]

    def spaces_geojson(self, building: str, floor: str) -> dict[str, Any]:
        """The floor's spaces as the server's GeoJSON FeatureCollection (local metres)."""
        url = f"/v1/buildings/{_seg(building)}/floors/{_seg(floor)}/spaces"
        return self._request("GET", url, retries=self.max_retries).json()

    def floorplan(self, building: str) -> dict[str, Any]:
        """The building's whole plan as OIL GeoJSON (``oil.floorplan.geojson.load_geojson``
        reads it back into the model)."""
        url = f"/v1/buildings/{_seg(building)}/floorplan"
        return self._request("GET", url, retries=self.max_retries).json()

    def spaces(self, building: str, floor: str) -> list[Space]:
        return [Space.from_feature(f) for f in self.spaces_geojson(building, floor)["features"]]

    # -- admin ----------------------------------------------------------------------------

    def import_floorplan(
        self,
        building: str,
        data: bytes | str | Path | Mapping[str, Any],
        *,
        format: str = "auto",
        units: str | float = "m",
        overrides: Mapping[str, str] | None = None,
        content_type: str | None = None,
    ) -> ImportReport:
        """(Re-)import a building's floor plan (admin token); the repair report."""
        if isinstance(data, Path):
            data = data.read_bytes()
        elif isinstance(data, Mapping):
            data = json.dumps(data).encode()
        elif isinstance(data, str):
            data = data.encode()
        if content_type is None:
            head = data.lstrip()[:1]
            content_type = "application/xml" if head == b"<" else "application/geo+json"
        params: list[tuple[str, str]] = [("format", format), ("units", str(units))]
        params += [("override", f"{k}={v}") for k, v in (overrides or {}).items()]
        r = self._request(
            "POST",
            f"/v1/admin/buildings/{_seg(building)}/floorplan",
            content=data,
            params=params,
            headers={"Content-Type": content_type},
        )
        return ImportReport.from_json(r.json())

    def health(self) -> bool:
        """True if the server answers and reaches its database."""
        try:
            return self._request("GET", "/healthz").json().get("status") == "ok"
        except (TransportError, APIError):
            return False
