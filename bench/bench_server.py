"""Server throughput in-process (no network): floor-plan import and bind upload.

Run: .venv/bin/python bench/bench_server.py [--binds 200 --scans 5 --backend sqlite|postgres|both]
       [--no-hooks] [--profile N]

Drives the real app through its ASGI test transport with the SDK. Each bind carries
``--scans`` inline scans of 8 readings. ``--no-hooks`` detaches the derived-state hooks
(bind filter, fingerprints, coverage, route networks) to time storage alone. PostgreSQL:
a scratch database ``oil_bench_<pid>`` on 127.0.0.1:5432 (dropped afterwards).
Prints wall-clock figures (and process CPU time per bind, less sensitive to a busy
machine); no assertions. ``--profile N``: cProfile over the bind loop, the N costliest
functions by cumulative time over every thread, import included (profiling slows the run:
its figures are not throughput).
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
import uuid
from collections.abc import Callable
from datetime import UTC, datetime, timedelta

import numpy as np
from _scratch_postgres import scratch_postgres


def _pg_url() -> tuple[str, Callable[[], None]]:
    return scratch_postgres("oil_bench")


def run(backend: str, *, n_binds: int, n_scans: int, hooks: bool, profile: int = 0) -> None:
    from fastapi.testclient import TestClient

    from client import OilClient, Reading, Scan
    from oil.floorplan.geojson import dump_geojson
    from oil.sim.building import generate_office_building
    from server.auth import create_token
    from server.main import create_app
    from server.settings import Settings

    drop = None
    tmp = tempfile.TemporaryDirectory()
    if backend == "sqlite":
        url = f"sqlite:///{tmp.name}/bench.db"
    else:
        url, drop = _pg_url()
    try:
        profs: list = []
        if profile:  # every thread (the app runs in the test client's and the threadpool's)
            import cProfile

            def _start(*_a: object) -> None:
                p = cProfile.Profile()
                profs.append(p)
                p.enable()

            threading.setprofile(_start)
            _start()
        app = create_app(Settings(database_url=url, derived_state=hooks))
        with TestClient(app) as tc:
            with app.state.sessionmaker() as s:
                admin_t = create_token(s, name="a", role="admin").token
                user_t = create_token(s, name="u", role="user").token
            admin = OilClient(base_url="http://testserver", token=admin_t, transport=tc._transport)
            user = OilClient(
                base_url="http://testserver",
                token=user_t,
                transport=tc._transport,
                device_id="bench",
            )
            plan = generate_office_building(seed=0)
            doc = dump_geojson(plan)
            t = time.perf_counter()
            report = admin.import_floorplan("bench", doc, format="geojson")
            t_import = time.perf_counter() - t
            rooms = [s.name for f in plan.floors for s in f.spaces if s.polygon is not None]
            rng = np.random.default_rng(0)
            t0 = datetime(2026, 1, 5, tzinfo=UTC)
            bssids = [f"0a:00:00:00:00:{i:02x}" for i in range(8)]
            lat = []
            cpu0 = time.process_time()
            for k in range(n_binds):
                start = t0 + timedelta(minutes=k)
                scans = [
                    Scan(
                        start + timedelta(seconds=j),
                        tuple(Reading(b, float(rng.integers(-90, -40))) for b in bssids),
                    )
                    for j in range(n_scans)
                ]
                t = time.perf_counter()
                user.submit_bind(
                    rooms[k % len(rooms)],
                    start,
                    start + timedelta(seconds=n_scans),
                    scans=scans,
                    bind_id=uuid.uuid4(),
                    building="bench",
                )
                lat.append(time.perf_counter() - t)
            cpu_ms = (time.process_time() - cpu0) / max(n_binds, 1) * 1000
            if profs:
                import pstats

                threading.setprofile(None)
                for p in profs:
                    p.disable()
                pstats.Stats(*profs).sort_stats("cumulative").print_stats(profile)
            lat_ms = np.asarray(lat) * 1000
            t = time.perf_counter()
            for _ in range(20):
                user.spaces("bench", plan.floors[0].name)
            t_spaces = (time.perf_counter() - t) / 20 * 1000
        print(
            f"{backend:8s} hooks={'on ' if hooks else 'off'}  import {report.spaces} spaces/"
            f"{report.portals} portals: {t_import * 1000:7.1f} ms | {n_binds} binds x "
            f"{n_scans} scans: median {np.median(lat_ms):6.1f} ms, p95 "
            f"{np.percentile(lat_ms, 95):6.1f} ms, {n_binds / (lat_ms.sum() / 1000):6.1f} "
            f"binds/s, {cpu_ms:5.1f} ms CPU/bind | "
            f"GET spaces ({len(plan.floors[0].spaces)}): {t_spaces:5.1f} ms"
        )
    finally:
        app.state.engine.dispose()
        tmp.cleanup()
        if drop:
            drop()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--binds", type=int, default=200)
    ap.add_argument("--scans", type=int, default=5)
    ap.add_argument("--backend", choices=["sqlite", "postgres", "both"], default="both")
    ap.add_argument("--no-hooks", action="store_true")
    ap.add_argument("--profile", type=int, default=0, metavar="N")
    args = ap.parse_args()
    for backend in ["sqlite", "postgres"] if args.backend == "both" else [args.backend]:
        run(
            backend,
            n_binds=args.binds,
            n_scans=args.scans,
            hooks=not args.no_hooks,
            profile=args.profile,
        )


if __name__ == "__main__":
    main()
