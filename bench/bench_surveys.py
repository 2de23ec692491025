"""Survey walks of a real mall floor through the service: upload rate, the cell
fingerprints' build time and download size (issue 13 §3).

Run: OIL_DATA_DIR=... .venv/bin/python bench/bench_surveys.py [--floor F4] [--walks 20]
       [--backend sqlite|postgres]

The app runs in process (``fastapi.testclient``) on a fresh database (a temporary SQLite
file, or a scratch PostgreSQL database dropped afterwards); the floor's plan is imported
(its route network built), then ``--walks`` traces of ``ilc/site1/<floor>`` are uploaded
one survey each (waypoints and every scan with its readings' ages), then the floor's cell
fingerprints are read: the first read builds them (timed), a second read with the ETag is
a 304. Prints walks/s, scans/s, the build's seconds and the document's size (JSON bytes,
and gzip-compressed, which is what an HTTP client that accepts gzip downloads).
No assertions.
"""

from __future__ import annotations

import argparse
import gzip
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    from _scratch_postgres import scratch_postgres
    from fastapi.testclient import TestClient

    from oil.datasets import ilc_site
    from oil.eval.mall_data import iter_mall_traces
    from oil.floorplan.mall import load_mall_floor
    from server.auth import create_token
    from server.main import create_app
    from server.settings import load_settings
    from tests.server.api.routes.test_surveys_mall import survey_of
    from tests.server.conftest import import_plan

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--floor", default="F4")
    ap.add_argument("--walks", type=int, default=20)
    ap.add_argument("--backend", choices=("sqlite", "postgres"), default="sqlite")
    args = ap.parse_args()
    site = ilc_site("site1")
    info = json.loads((site / args.floor / "floor_info.json").read_text())["map_info"]
    building = load_mall_floor(
        (site / args.floor / "geojson_map.json").read_bytes(),
        floor_name=args.floor,
        level=1,
        width=info["width"],
        height=info["height"],
        building_name="site1",
    ).building
    traces = list(iter_mall_traces(site, args.floor, limit=args.walks))
    bodies = [survey_of(tr) for tr in traces]
    for b in bodies:
        b["floor"] = args.floor
    drop = None
    with tempfile.TemporaryDirectory() as tmp:
        if args.backend == "postgres":
            url, drop = scratch_postgres("oil_bench_surveys")
        else:
            url = f"sqlite:///{tmp}/bench.db"
        app = create_app(load_settings(database_url=url, request_timeout=0))
        with TestClient(app) as client:
            with app.state.sessionmaker() as s:
                admin = create_token(s, name="admin", role="admin").token
                user = create_token(s, name="surveyor", role="user").token
            hdr = {"Authorization": f"Bearer {user}"}
            t0 = time.perf_counter()
            assert import_plan(client, {"Authorization": f"Bearer {admin}"}, "site1", building)
            t_import = time.perf_counter() - t0
            t0 = time.perf_counter()
            for b in bodies:
                r = client.post("/v1/surveys", json=b, headers=hdr)
                assert r.status_code == 201, r.text
            t_up = time.perf_counter() - t0
            params = {"building": "site1", "floor": args.floor}
            t0 = time.perf_counter()
            r = client.get("/v1/fingerprints/cells", params=params, headers=hdr)
            t_build = time.perf_counter() - t0
            assert r.status_code == 200, r.text
            wire = int(r.headers.get("content-length") or len(gzip.compress(r.content)))
            t0 = time.perf_counter()
            r2 = client.get(
                "/v1/fingerprints/cells",
                params=params,
                headers={**hdr, "If-None-Match": r.headers["ETag"]},
            )
            t_304 = time.perf_counter() - t0
            t0 = time.perf_counter()
            client.get("/v1/fingerprints/cells", params=params, headers=hdr)
            t_stored = time.perf_counter() - t0
        app.state.engine.dispose()
        if drop is not None:
            drop()
    doc = r.json()
    n_scans = sum(len(b["scans"]) for b in bodies)
    n_readings = sum(len(s["readings"]) for b in bodies for s in b["scans"])
    print(f"{args.backend} {args.floor}: plan import {t_import:.1f} s")
    print(
        f"upload: {len(bodies)} walks ({n_scans} scans) in {t_up:.2f} s = "
        f"{len(bodies) / t_up:.1f} walks/s, {n_scans / t_up:.0f} scans/s, "
        f"{n_readings / t_up:.0f} readings/s ({n_readings} readings)"
    )
    print(
        f"first read (build): {t_build:.2f} s; stored read {t_stored * 1000:.0f} ms; "
        f"304 {r2.status_code} in {t_304 * 1000:.0f} ms"
    )
    print(
        f"document: {len(doc['xy'])} cells x {len(doc['ap_ids'])} APs, {doc['scans']} scans "
        f"placed; {len(r.content) / 1e6:.2f} MB JSON, {wire / 1e6:.2f} MB on the wire (gzip)"
    )


if __name__ == "__main__":
    main()
