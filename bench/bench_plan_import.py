"""A large floor plan through the admin import endpoint: seconds per request.

Run: .venv/bin/python bench/bench_plan_import.py [--side 100] [--backend sqlite|postgres]
       [--no-derived] [--phases] [--repeat 1]

The plan is OIL GeoJSON of one floor: ``side x side`` rooms of 3 x 3 m (every tenth row a
corridor), no portals, posted once through the app in process (``fastapi.testclient``) on a
new database; with derived state (the default) the route network is built as the server
builds it (a child process from 5,000 vertices). Prints the body's size, the status and
the request's wall-clock seconds (no assertions); ``--phases`` also the wall-clock seconds
of each step of the import (the service functions timed where the import calls them; the
route build split into the child's own build and the rest: start-up, transfer);
``--repeat N`` posts it N times, each as a new building, to one app (the first import
after the app's start, then imports on a running server). PostgreSQL: a database
``oil_bench_plan_import`` made for the run and dropped after it, on the server of
``OIL_BENCH_PG_URL`` (default ``postgresql+psycopg://postgres@127.0.0.1:5432/test``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def grid_plan(side: int) -> bytes:
    """``side x side`` rooms of 3 m on one floor, as OIL GeoJSON."""
    features: list[dict[str, Any]] = []
    for i in range(side):
        for j in range(side):
            x, y = 3.0 * i, 3.0 * j
            corridor = j % 10 == 0
            ring = [[x, y], [x + 3, y], [x + 3, y + 3], [x, y + 3], [x, y]]
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Polygon", "coordinates": [ring]},
                    "properties": {
                        "oil:feature": "space",
                        "floor": "F1",
                        "name": f"R{i}-{j}",
                        "type_code": "CORR" if corridor else "OFF",
                        "category": "corridor" if corridor else "room",
                        "centroid": [x + 1.5, y + 1.5],
                        "triangles": [],
                    },
                }
            )
    doc = {
        "type": "FeatureCollection",
        "oil:format": "oil-building",
        "oil:version": 1,
        "oil:building": {"name": "grid", "metadata": {}},
        "oil:floors": [{"name": "F1", "level": 0, "elevation": 0.0}],
        "features": features,
    }
    return json.dumps(doc).encode()


PG_DB = "oil_bench_plan_import"

#: (module, attribute, phase): the import's steps, timed where ingest.py calls them.
PHASES = (
    ("server.services.plan_limits", "check_document", "check document"),
    ("oil.floorplan.geojson", "building_from_geojson", "parse"),
    ("oil.floorplan.geojson", "validate_and_repair", "validate and repair"),
    ("server.services.plan_limits", "check_building", "check building"),
    ("server.services.plan_limits", "build_routes", "route build"),
    ("server.services.buildings", "store_plan", "store plan"),
    ("server.services.routes", "store", "store network"),
    ("server.services.floorplans", "import_report", "report"),
)


def time_phases() -> dict[str, float]:
    """Wrap the functions of :data:`PHASES` with timers; the dict they add seconds to
    (``route build (child)``: the child's own build seconds)."""
    import functools
    import importlib

    from server.organic.pipeline import BindPipeline

    seconds: dict[str, float] = {}

    def timed(fn: Any, phase: str) -> Any:
        @functools.wraps(fn)
        def run(*a: Any, **k: Any) -> Any:
            t0 = time.perf_counter()
            try:
                out = fn(*a, **k)
            finally:
                seconds[phase] = seconds.get(phase, 0.0) + time.perf_counter() - t0
            if phase == "route build":
                seconds["route build (child)"] = out.build_s
            return out

        return run

    for module, attr, phase in PHASES:
        mod = importlib.import_module(module)
        setattr(mod, attr, timed(getattr(mod, attr), phase))
    BindPipeline.after_import = timed(BindPipeline.after_import, "after_import")  # type: ignore[method-assign]
    return seconds


def _pg(admin_url: str, *statements: str) -> None:
    """Run statements outside a transaction (CREATE/DROP DATABASE) on the admin URL."""
    from sqlalchemy import create_engine, text

    engine = create_engine(admin_url, isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        for sql in statements:
            conn.execute(text(sql))
    engine.dispose()


def _report(args: argparse.Namespace, body: bytes, r: Any, seconds: float, k: int) -> None:
    out = r.json()
    print(
        f"{args.backend}: {args.side * args.side} rooms, {len(body) / 1e6:.1f} MB, "
        f"derived state {'off' if args.no_derived else 'on'}"
        + (f", import {k + 1} of {args.repeat}" if args.repeat > 1 else "")
        + f": {r.status_code} in {seconds:.2f} s"
        + (f" ({out['spaces']} spaces stored)" if r.status_code == 200 else f" ({out})")
    )


def _print_phases(phases: dict[str, float], seconds: float) -> None:
    phases["rest (commit, HTTP, ...)"] = seconds - sum(
        v for k, v in phases.items() if k != "route build (child)"
    )
    for phase, s in phases.items():
        print(f"  {phase:28s} {s:6.2f} s")
    phases.clear()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--side", type=int, default=100)
    ap.add_argument("--backend", choices=("sqlite", "postgres"), default="sqlite")
    ap.add_argument("--no-derived", action="store_true", help="OIL_DERIVED_STATE=false")
    ap.add_argument("--phases", action="store_true", help="print each step's seconds")
    ap.add_argument(
        "--repeat", type=int, default=1, help="imports, each as a new building, one app"
    )
    args = ap.parse_args()
    phases = time_phases() if args.phases else None

    from fastapi.testclient import TestClient
    from sqlalchemy.engine import make_url

    from server.auth import create_token
    from server.db import make_engine, migrate
    from server.main import create_app
    from server.settings import Settings

    tmp = tempfile.TemporaryDirectory()
    admin_url = os.environ.get(
        "OIL_BENCH_PG_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test"
    )
    if args.backend == "sqlite":
        url = f"sqlite:///{tmp.name}/oil.db"
    else:
        url = str(make_url(admin_url).set(database=PG_DB))
        _pg(admin_url, f"DROP DATABASE IF EXISTS {PG_DB}", f"CREATE DATABASE {PG_DB}")
    engine = make_engine(url)
    migrate(engine)
    engine.dispose()
    body = grid_plan(args.side)
    app = create_app(Settings(database_url=url, derived_state=not args.no_derived))
    with TestClient(app) as client:
        with app.state.sessionmaker() as s:
            token = create_token(s, name="bench-admin", role="admin").token
        for k in range(args.repeat):
            t0 = time.perf_counter()
            r = client.post(
                f"/v1/admin/buildings/grid{'' if k == 0 else k + 1}/floorplan",
                content=body,
                headers={
                    "Authorization": f"Bearer {token}",
                    "Content-Type": "application/geo+json",
                },
            )
            seconds = time.perf_counter() - t0
            _report(args, body, r, seconds, k)
            if phases is not None:
                _print_phases(phases, seconds)
    app.state.engine.dispose()
    tmp.cleanup()
    if args.backend == "postgres":
        _pg(admin_url, f"DROP DATABASE IF EXISTS {PG_DB}")


if __name__ == "__main__":
    main()
