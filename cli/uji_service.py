"""UJIIndoorLoc through the product (issue 16): floor plan import, bind replay, on-device
localization from the served fingerprints.

:func:`run_uji_service` starts the OIL app in process on a fresh database (a temporary
SQLite file, or ``database_url``) and talks to it over its HTTP API with the SDK
(``fastapi.testclient`` transport: the same routes, pipeline and database code as a
deployment, without sockets):

1. the floor plan of :func:`oil.eval.uji_plan.uji_buildings` (Voronoi cells around each
   reference point, per building and floor) is imported through the admin endpoint;
2. the training scans are replayed as binds (:func:`oil.eval.uji_plan.uji_binds`, in
   timestamp order), scans inline, one SDK client per UJI user and phone (device model
   ``phone-<PHONEID>``), so the erroneous-bind filter and the per-model calibration run
   as they would in a deployment;
3. each building's fingerprints, reference scans (``GET /v1/fingerprints/scans``) and
   calibration are downloaded through the SDK and a :class:`client.DeviceLocalizer` per
   phone model localizes the test scans on the "device" (no network) with the localizer
   ``oil eval uji`` runs in process (:func:`oil.localize.defaults.make_localizer`).

The figures (building / floor hit, errors) are computed as ``oil eval uji``'s
(:func:`oil.eval.uji.metrics`) so the two can be compared on the same split.
"""

from __future__ import annotations

import tempfile
import time
import uuid
from datetime import UTC, datetime
from typing import Any, Literal

import numpy as np

from oil.eval.uji import UJIData, metrics
from oil.eval.uji_plan import bssid, uji_binds, uji_buildings


def _scan(data: UJIData, row: int, bssids: list[str]) -> Any:
    from client import Reading, Scan

    r = data.rssi[row]
    heard = np.flatnonzero(np.isfinite(r))
    t = datetime.fromtimestamp(int(data.timestamp[row]), UTC)
    return Scan(t, tuple(Reading(bssids[j], float(r[j])) for j in heard))


def replay(
    base: dict[str, Any],
    tokens: dict[int, str],
    train: UJIData,
    progress: Any = None,
) -> dict[str, Any]:
    """Every training bind through ``POST /v1/binds``; counts and throughput."""
    from client import OilClient

    bssids = [bssid(a) for a in train.ap_ids]
    clients: dict[tuple[int, int], OilClient] = {}
    binds = uji_binds(train)
    sent = skipped = 0
    t0 = time.perf_counter()
    for b in binds:
        scans = [s for s in (_scan(train, r, bssids) for r in b.rows) if s.readings]
        if not scans:
            skipped += 1
            continue
        key = (b.user, b.phone)
        if key not in clients:
            clients[key] = OilClient(
                token=tokens[b.user],
                device_id=f"uji-u{b.user}-p{b.phone}",
                device_model=f"phone-{b.phone}",
                **base,
            )
        start, end = scans[0].timestamp, scans[-1].timestamp
        clients[key].submit_bind(
            b.space, start, end, scans=scans, bind_id=uuid.uuid4(), building=b.building
        )
        sent += 1
        if progress is not None:
            progress(1)
    wall = time.perf_counter() - t0
    return {
        "binds": sent,
        "binds_without_readings": skipped,
        "scans": int(sum(len(b.rows) for b in binds)),
        "wall_s": wall,
        "binds_per_s": sent / wall if wall else None,
        "devices": len(clients),
    }


def localize_on_device(
    user: Any,
    buildings: list[str],
    test: UJIData,
    progress: Any = None,
    *,
    method: Literal["oil", "thesis"] = "oil",
    reference_scans: bool = True,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Download fingerprints, reference scans and calibrations, localize ``test`` per phone
    model (``reference_scans=False``: fit on the fingerprints alone)."""
    from client import DeviceLocalizer

    scopes, refs, cals = [], [], {}
    size: dict[str, dict[str, dict[str, int]]] = {}
    for b in buildings:
        size[b] = {}
        for kind, url in (
            ("fingerprints", "/v1/fingerprints"),
            ("scans", "/v1/fingerprints/scans"),
        ):
            r = user._http.get(url, params={"building": b}, headers={"Accept-Encoding": "gzip"})
            r.raise_for_status()
            size[b][kind] = {"bytes": len(r.content), "wire_bytes": r.num_bytes_downloaded}
        scopes.append((b, user.fingerprints(b).value))
        refs.append((b, user.reference_scans(b).value))
        cals[b] = user.calibration(b).value
    bssids = [bssid(a) for a in test.ap_ids]
    n = len(test)
    pb, pf, xy = np.full(n, -1), np.full(n, -1), np.full((n, 2), np.nan)
    ms = np.zeros(n)
    n_refs = 0
    for phone in np.unique(test.phone):
        loc = DeviceLocalizer(device_model=f"phone-{phone}", method=method)
        loc.fit(scopes, calibrations=cals, scans=refs if reference_scans else ())
        n_refs = loc.n_reference_scans_
        for i in np.flatnonzero(test.phone == phone):
            scan = {
                bssids[j]: float(test.rssi[i, j]) for j in np.flatnonzero(np.isfinite(test.rssi[i]))
            }
            t = time.perf_counter()
            res = loc.localize(scan)
            ms[i] = (time.perf_counter() - t) * 1e3
            if res.building is not None:
                pb[i] = int(res.building.removeprefix("uji-b"))
                pf[i] = int(res.floor) if res.floor is not None else -1
            if res.position is not None:
                xy[i] = res.position
            if progress is not None:
                progress(1)
    out = {
        "download": size,
        "download_bytes": {
            k: sum(v[k]["bytes"] for v in size.values()) for k in ("fingerprints", "scans")
        },
        "download_wire_bytes": {
            k: sum(v[k]["wire_bytes"] for v in size.values()) for k in ("fingerprints", "scans")
        },
        "reference_scans": n_refs,
        "device_method": method,
        "localize_ms_median": float(np.median(ms)),
    }
    return out, {"building": pb, "floor": pf, "xy": xy}


def run_uji_service(
    train: UJIData,
    test: UJIData,
    *,
    database_url: str | None = None,
    filter_enabled: bool = True,
    reference_scans: bool = True,
    progress: Any = None,
) -> dict[str, Any]:
    """Import, replay, localize (the module doc); the result document.
    ``reference_scans=False``: the device fits on the fingerprints alone."""
    from fastapi.testclient import TestClient
    from sqlalchemy import func, select

    from client import OilClient
    from oil.floorplan.geojson import dump_geojson
    from server.auth import create_token
    from server.db import make_engine, migrate
    from server.main import create_app
    from server.models import BindRow
    from server.settings import OrganicSettings, Settings

    tmp = tempfile.TemporaryDirectory()
    url = database_url or f"sqlite:///{tmp.name}/uji.db"
    engine = make_engine(url)
    migrate(engine)
    engine.dispose()
    settings = Settings(database_url=url, organic=OrganicSettings(enabled=filter_enabled))
    app = create_app(settings)
    plans = uji_buildings(train)
    try:
        with TestClient(app) as tc, app.state.sessionmaker() as s:
            admin = create_token(s, name="uji-admin", role="admin").token
            tokens = {
                int(u): create_token(s, name=f"uji-user-{u}", role="user").token
                for u in np.unique(train.user)
            }
            base = {"base_url": "http://testserver", "transport": tc._transport}
            t0 = time.perf_counter()
            with OilClient(token=admin, **base) as a:
                for plan in plans:
                    a.import_floorplan(plan.name, dump_geojson(plan), format="geojson")
            import_s = time.perf_counter() - t0
            rep = replay(base, tokens, train, progress)
            with OilClient(token=next(iter(tokens.values())), **base) as user:
                dev, pred = localize_on_device(
                    user,
                    [p.name for p in plans],
                    test,
                    progress,
                    reference_scans=reference_scans,
                )
        with app.state.sessionmaker() as s:
            statuses = dict(
                s.execute(select(BindRow.status, func.count()).group_by(BindRow.status)).all()
            )
    finally:
        app.state.engine.dispose()
        tmp.cleanup()
    out: dict[str, Any] = dict(metrics(test, pred["building"], pred["floor"], pred["xy"]))
    out.update(
        {
            "n_train": len(train),
            "import_s": import_s,
            "spaces": sum(len(f.spaces) for p in plans for f in p.floors),
            "replay": rep,
            "bind_statuses": statuses,
            "filter_enabled": filter_enabled,
            **dev,
        }
    )
    return out
