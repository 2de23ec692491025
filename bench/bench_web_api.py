"""Benchmark: what the web map's API costs (figures, not asserts).

1. The mall's route network (ILC site 1, 5 floors) served whole vs ``?floor=`` (JSON and
   gzip bytes, per floor): what one floor switch of the map downloads.
2. On SQLite (a temp file), through the real app: ``GET /v1/admin/binds`` pages over
   ``--binds`` binds (first page, a page reached by cursor deep down, filtered by status),
   and ``GET .../positions`` over ``--devices`` devices x ``--per-device`` positions
   (latest + trail of 10), each the median of ``--repeat`` requests.

    .venv/bin/python bench/bench_web_api.py [--binds 20000] [--devices 200] [--per-device 500]
"""

from __future__ import annotations

import argparse
import gzip
import json
import statistics
import sys
import tempfile
import time
import uuid
from datetime import UTC, datetime, timedelta
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from oil.datasets import ilc_site


def routes_sizes(site: Path) -> None:
    from oil.floorplan.mall import load_mall_site
    from oil.routes.build import build_route_network
    from server.services.routes import floor_subset

    if not (site / "F1" / "geojson_map.json").is_file():
        print(f"mall data not found in {site}: routes part skipped")
        return
    building = load_mall_site(site).building
    doc = build_route_network(building).to_geojson()

    def size(d: dict) -> tuple[int, int]:
        raw = json.dumps(d).encode()
        return len(raw), len(gzip.compress(raw, 6))

    full = size(doc)
    n = len(doc["features"])
    print(
        f"mall {site.name} routes: {n} features, whole {full[0] / 1e6:.2f} MB JSON, "
        f"{full[1] / 1e6:.2f} MB gzip"
    )
    for f in building.floors:
        sub = floor_subset(doc, f.name)
        s = size(sub)
        print(
            f"  ?floor={f.name:>3}: {len(sub['features']):6d} features, {s[0] / 1e6:.2f} MB JSON,"
            f" {s[1] / 1e6:.3f} MB gzip ({100 * s[0] / full[0]:.0f} % of whole)"
        )


def _median_ms(fn, repeat: int) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000 * statistics.median(times)


def _seed(app, n_binds: int, n_devices: int, per_device: int) -> str:  # type: ignore[no-untyped-def]
    from sqlalchemy import insert, select

    from server.auth import create_token
    from server.models import BindRow, DeviceRow, PositionRow, SpaceRow, UserRow, table

    with app.state.sessionmaker() as s:
        token = create_token(s, name="admin", role="admin").token
        user = s.scalar(select(UserRow))
        spaces = list(
            s.execute(select(SpaceRow.id, SpaceRow.name, SpaceRow.building_id, SpaceRow.floor_id))
        )
        floor1 = [sp for sp in spaces if sp.floor_id == min(x.floor_id for x in spaces)]
        devs = s.scalars(
            insert(table(DeviceRow)).returning(table(DeviceRow).c.id),
            [
                {
                    "user_id": user.id,
                    "client_id": f"d{i}",
                    "model": "Pixel 7",
                    "created_at": datetime.now(UTC),
                    "positions_consent": True,
                }
                for i in range(max(n_devices, 1))
            ],
        ).all()
        t0 = datetime(2026, 1, 5, tzinfo=UTC)
        rows = []
        for i in range(n_binds):
            sp = floor1[i % len(floor1)]
            rows.append(
                {
                    "client_uuid": uuid.uuid4(),
                    "user_id": user.id,
                    "device_id": devs[i % len(devs)],
                    "building_id": sp.building_id,
                    "space_id": sp.id,
                    "space_name": sp.name,
                    "start_time": t0 + timedelta(seconds=i),
                    "end_time": t0 + timedelta(seconds=i + 60),
                    "received_at": t0,
                    "status": ("accepted", "rejected", "pending")[i % 3],
                    "cluster": 0,
                    "filter_details": {"reason": "contrast", "score": 0.5},
                    "orphaned": False,
                }
            )
        if rows:
            s.execute(insert(table(BindRow)), rows)
        now = datetime.now(UTC)
        prow = []
        for k, d in enumerate(devs[:n_devices]):
            for j in range(per_device):
                prow.append(
                    {
                        "device_id": d,
                        "building_id": floor1[0].building_id,
                        "floor_id": floor1[0].floor_id,
                        "space_name": floor1[j % len(floor1)].name,
                        "x": float(j % 14),
                        "y": float(k % 6),
                        "probability": 0.8,
                        "uncertainty_m": 2.0,
                        "source": "wifi",
                        "received_at": now,
                        "time": now - timedelta(seconds=per_device - j),
                    }
                )
        for a in range(0, len(prow), 20_000):
            s.execute(insert(table(PositionRow)), prow[a : a + 20_000])
        s.commit()
    return token


def api_timings(n_binds: int, n_devices: int, per_device: int, repeat: int) -> None:
    from fastapi.testclient import TestClient

    from oil.floorplan.geojson import dumps_geojson
    from oil.sim.building import generate_office_building
    from server.main import create_app
    from server.settings import Settings

    d = tempfile.mkdtemp(prefix="oil-bench-web-")
    app = create_app(Settings(database_url=f"sqlite:///{d}/web.db"))
    with TestClient(app) as c:
        from server.auth import create_token

        with app.state.sessionmaker() as s:
            boot = create_token(s, name="boot", role="admin").token
        r = c.post(
            "/v1/admin/buildings/office/floorplan",
            content=dumps_geojson(generate_office_building()),
            headers={"Authorization": f"Bearer {boot}", "Content-Type": "application/geo+json"},
        )
        assert r.status_code == 200, r.text
        t0 = time.perf_counter()
        token = _seed(app, n_binds, n_devices, per_device)
        print(
            f"\nSQLite, seeded {n_binds} binds and {n_devices} x {per_device} positions in "
            f"{time.perf_counter() - t0:.1f} s"
        )
        h = {"Authorization": f"Bearer {token}"}
        cursor = None
        for _ in range(min(50, n_binds // 100)):
            cursor = c.get(
                "/v1/admin/binds",
                params={"limit": 100, **({"cursor": cursor} if cursor else {})},
                headers=h,
            ).json()["next_cursor"]
        cases = {
            "binds page 1 (limit 100)": ("/v1/admin/binds", {"limit": 100}),
            "binds page 51 by cursor": ("/v1/admin/binds", {"limit": 100, "cursor": cursor}),
            "binds status=rejected, floor F1": (
                "/v1/admin/binds",
                {"limit": 100, "status": "rejected", "building": "office", "floor": "F1"},
            ),
            "bind-stats floor F1": ("/v1/buildings/office/floors/F1/bind-stats", {}),
            "positions floor F1 (trail 10)": (
                "/v1/buildings/office/floors/F1/positions",
                {"trail": 10},
            ),
        }
        for name, (url, params) in cases.items():
            ms = _median_ms(
                lambda u=url, p=params: c.get(u, params=p, headers=h).raise_for_status(), repeat
            )
            print(f"  {name:34s} {ms:8.1f} ms (median of {repeat})")
        r = c.get("/v1/buildings/office/floors/F1/positions", headers=h)
        etag = r.headers["ETag"]
        ms = _median_ms(
            lambda: c.get(
                "/v1/buildings/office/floors/F1/positions", headers={**h, "If-None-Match": etag}
            ),
            repeat,
        )
        print(
            f"  {'positions floor F1, 304 revalidation':34s} {ms:8.1f} ms; "
            f"200 body {len(r.content)} bytes"
        )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--site", type=Path, default=ilc_site("site1"))
    ap.add_argument("--binds", type=int, default=20_000)
    ap.add_argument("--devices", type=int, default=200)
    ap.add_argument("--per-device", type=int, default=500)
    ap.add_argument("--repeat", type=int, default=7)
    a = ap.parse_args()
    print(f"python {sys.version.split()[0]}")
    routes_sizes(a.site)
    api_timings(a.binds, a.devices, a.per_device, a.repeat)


if __name__ == "__main__":
    main()
