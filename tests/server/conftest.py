"""Server test helpers: a building imported through the API, scan payload factories."""

from __future__ import annotations

import uuid
from collections.abc import Callable, Mapping, Sequence
from datetime import UTC, datetime, timedelta
from typing import Any

import pytest

T0 = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)


def iso(t: datetime) -> str:
    return t.isoformat().replace("+00:00", "Z")


def scan_payload(t: datetime, n: int = 3, rssi: float = -60.0) -> dict[str, Any]:
    return {
        "timestamp": iso(t),
        "readings": [
            {"bssid": f"00:11:22:33:44:{i:02x}", "rssi": rssi - 5 * i, "frequency": 2412 + 5 * i}
            for i in range(n)
        ],
    }


def bind_payload(
    space: str = "1-A",
    *,
    building: str | None = "tiny",
    start: datetime = T0,
    seconds: float = 60,
    scans: int | None = 3,
    client_id: str = "phone-1",
    model: str = "Pixel 7",
    bind_id: uuid.UUID | None = None,
    readings: Sequence[Mapping[str, float]] | None = None,
) -> dict[str, Any]:
    """A ``POST /v1/binds`` body; ``readings``: one ``{bssid: dBm}`` per inline scan
    (instead of ``scans`` scans of :func:`scan_payload`'s fixed readings)."""
    end = start + timedelta(seconds=seconds)
    body: dict[str, Any] = {
        "id": str(bind_id or uuid.uuid4()),
        "space": space,
        "start": iso(start),
        "end": iso(end),
        "device": {"client_id": client_id, "model": model},
    }
    if building is not None:
        body["building"] = building
    if readings is not None:
        step = seconds / max(len(readings), 1)
        body["scans"] = [
            {
                "timestamp": iso(start + timedelta(seconds=i * step)),
                "readings": [{"bssid": b, "rssi": v} for b, v in scan.items()],
            }
            for i, scan in enumerate(readings)
        ]
    elif scans:
        step = seconds / max(scans, 1)
        body["scans"] = [scan_payload(start + timedelta(seconds=i * step)) for i in range(scans)]
    return body


def import_plan(client: Any, headers: dict[str, str], name: str, building: Any) -> Any:
    """``POST /v1/admin/buildings/{building}/floorplan`` with ``building`` as OIL GeoJSON."""
    from oil.floorplan.geojson import dumps_geojson

    return client.post(
        f"/v1/admin/buildings/{name}/floorplan",
        content=dumps_geojson(building),
        headers={**headers, "Content-Type": "application/geo+json"},
    )


@pytest.fixture
def imported(app_client, admin_token, auth, tiny_building) -> dict[str, Any]:
    """``tiny_building`` imported through the admin endpoint (as OIL GeoJSON)."""
    r = import_plan(app_client, auth(admin_token), "tiny", tiny_building)
    assert r.status_code == 200, r.text
    return r.json()


@pytest.fixture
def post_bind(app_client, user_token, auth) -> Callable[..., Any]:
    def _post(body: dict[str, Any], token: str | None = None):
        return app_client.post("/v1/binds", json=body, headers=auth(token or user_token))

    return _post


@pytest.fixture
def make_bind() -> Callable[..., dict[str, Any]]:
    """``make_bind(space="1-A", *, building="tiny", start=T0, seconds=60, scans=3, ...)``."""
    return bind_payload


@pytest.fixture
def make_scan() -> Callable[..., dict[str, Any]]:
    """``make_scan(t, n=3, rssi=-60.0)``: one scan payload with ``n`` readings."""
    return scan_payload


@pytest.fixture
def no_derived_hooks() -> bool:
    """Marks a test as storage alone: its app is built with ``derived_state=False`` (no
    bind pipeline, no route networks; see the ``settings`` fixture below). The fuzz, demo
    and SDK tests keep derived state."""
    return True


@pytest.fixture
def settings(settings, request):
    """The root ``settings``, with ``derived_state=False`` for tests that ask for
    ``no_derived_hooks``."""
    if "no_derived_hooks" in request.fixturenames:
        return settings.model_copy(update={"derived_state": False})
    return settings


def use_config(app: Any, **changes: Any) -> Any:
    """Rebuild ``app``'s bind pipeline with these filter parameters (fresh memos and
    caches, as a restarted server with those settings); the new pipeline."""
    from dataclasses import replace

    from server.organic.pipeline import BindPipeline

    old = app.state.pipeline
    app.state.pipeline = BindPipeline(
        replace(old.config, **changes),
        cache=old.caches.enabled,
        cache_max_binds=old.caches.max_binds,
    )
    return app.state.pipeline


class WrappedPipeline:
    """A bind pipeline wrapped: ``before``/``after`` run around ``on_bind_stored`` (in the
    bind's transaction); ``committed`` and ``rolled_back`` pass through."""

    def __init__(self, inner: Any, *, before: Any = None, after: Any = None) -> None:
        self.inner, self.before, self.after = inner, before, after

    def on_bind_stored(self, session: Any, tx: Any) -> Any:
        if self.before is not None:
            self.before(session, tx.bind)
        out = self.inner.on_bind_stored(session, tx)
        if self.after is not None:
            self.after(session, tx.bind)
        return out

    def committed(self, tx: Any) -> None:
        self.inner.committed(tx)

    def rolled_back(self, tx: Any) -> None:
        self.inner.rolled_back(tx)


def examine(
    session: Any, pipeline: Any, space: Any, *, cache: Any = None, writes: Any = None, **kw: Any
) -> Any:
    """One examination of ``space`` by ``pipeline`` (its config), from ``cache`` (lock
    held) or from SQL; ``writes``: this transaction's status writes so far."""
    from server.organic.examine import examine_space
    from server.organic.inputs import CacheInputs
    from server.organic.statuses import StatusWrites

    inputs = CacheInputs(cache, extra=kw.pop("extra", None)) if cache is not None else pipeline.sql
    return examine_space(
        session,
        space=space,
        config=kw.pop("config", pipeline.config),
        inputs=inputs,
        writes=writes if writes is not None else StatusWrites(),
        nbr_ids=pipeline.neighbours(session, space),
        **kw,
    )
