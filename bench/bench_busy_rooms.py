"""The bind filter in busy, adjacent rooms (issue 16): rejection precision and recall.

Run: .venv/bin/python bench/bench_busy_rooms.py [--mode api|in-process|both]
       [--backend sqlite|postgres|both] [--users 8] [--binds-per-user 200] [--rooms 4]
       [--p-error 0.1] [--workers 2] [--env KEY=VALUE ...] [--json OUT]

The stream is :func:`oil.sim.bind_stream.busy_adjacent_stream`: ``--users`` people, each
``--binds-per-user`` binds with 3 inline scans, to ``--rooms`` neighbouring rooms of the
benchmark office's ground floor, a share ``--p-error`` of the binds naming another of those
rooms. ``--mode api`` runs ``bench_ingest.py --adjacent`` (a real ``uvicorn`` with
``--workers`` processes, 8 concurrent SDK clients); ``--mode in-process`` posts the same
binds one after the other through the app (``fastapi.testclient``; the filter code of the
server, no HTTP, no concurrency), which is what the test
``tests/server/services/test_organic_busy_rooms.py`` runs at a smaller size.
``--env`` sets server settings in both modes (``OIL_FILTER_METHOD=thesis``, ...).
Prints the final statuses and the filter's rejection precision / recall. No assertions.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))


def in_process(args: argparse.Namespace, backend: str) -> dict[str, Any]:
    """Every bind of the stream through the app in process, in time order."""
    from fastapi.testclient import TestClient
    from sqlalchemy import select

    from client import OilClient
    from oil.floorplan.geojson import dump_geojson
    from oil.sim.bind_stream import busy_adjacent_stream, rejection_scores
    from oil.sim.building import generate_office_building
    from server.auth import create_token
    from server.db import make_engine, migrate
    from server.main import create_app
    from server.models import BindRow
    from server.settings import Settings

    tmp = tempfile.TemporaryDirectory()
    drop = None
    if backend == "sqlite":
        url = f"sqlite:///{tmp.name}/busy.db"
    else:
        from _scratch_postgres import scratch_postgres

        url, drop = scratch_postgres("oil_bench_busy")
    saved = {k: os.environ.get(k) for k in _env(args)}
    os.environ.update(_env(args))
    try:
        engine = make_engine(url)
        migrate(engine)
        engine.dispose()
        app = create_app(Settings(database_url=url))
        plan = generate_office_building(seed=0)
        stream = busy_adjacent_stream(
            plan,
            rooms=args.rooms,
            users=args.users,
            binds_per_user=args.binds_per_user,
            p_error=args.p_error,
        )
        with TestClient(app) as tc, app.state.sessionmaker() as s:
            admin = create_token(s, name="admin", role="admin").token
            users = [create_token(s, name=f"u{i}", role="user").token for i in range(args.users)]
            kw = {"base_url": "http://testserver", "transport": tc._transport}
            with OilClient(token=admin, **kw) as a:
                a.import_floorplan("bench", dump_geojson(plan), format="geojson")
            clients = [
                OilClient(token=t, device_id=f"dev-{i}", device_model="bench", **kw)
                for i, t in enumerate(users)
            ]
            t0 = time.perf_counter()
            ids = [_post(clients, b) for b in stream]
            wall = time.perf_counter() - t0
        with app.state.sessionmaker() as s:
            status = dict(s.execute(select(BindRow.client_uuid, BindRow.status)).all())
        app.state.engine.dispose()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        tmp.cleanup()
        if drop:
            drop()
    wrong = np.array([b.wrong for b in stream])
    rejected = np.array([status.get(i) == "rejected" for i in ids])
    p, rec = rejection_scores(wrong, rejected)
    return _report(
        "in-process",
        backend,
        args,
        len(stream),
        wall,
        int(wrong.sum()),
        int(rejected.sum()),
        p,
        rec,
    )


def _post(clients: list[Any], b: Any) -> Any:
    """Submit one stream bind (scans inline) from its user's SDK client; its bind id."""
    import uuid
    from datetime import timedelta

    from client import Reading, Scan

    bid = uuid.uuid4()
    scans = [
        Scan(b.start + timedelta(seconds=j), tuple(Reading(m, v) for m, v in sc))
        for j, sc in enumerate(b.scans)
    ]
    end = b.start + timedelta(seconds=b.seconds)
    clients[b.user].submit_bind(b.claimed, b.start, end, scans=scans, bind_id=bid, building="bench")
    return bid


def _report(
    mode: str,
    backend: str,
    args: argparse.Namespace,
    n: int,
    wall: float,
    wrong: int,
    rejected: int,
    p: float,
    r: float,
) -> dict[str, Any]:
    res = {
        "mode": mode,
        "backend": backend,
        "binds": n,
        "rooms": args.rooms,
        "env": _env(args),
        "wrong_binds": wrong,
        "rejected": rejected,
        "rejection_precision": p,
        "rejection_recall": r,
        "wall_s": wall,
    }
    print(
        f"{mode:10s} {backend:8s} {n} binds to {args.rooms} adjacent rooms, env {_env(args)}: "
        f"{wrong} wrong, {rejected} rejected: precision {p:.3f}, "
        f"recall {r:.3f} ({wall:.1f} s)",
        flush=True,
    )
    return res


def _env(args: argparse.Namespace) -> dict[str, str]:
    return dict(kv.partition("=")[::2] for kv in args.env or ())


def api(args: argparse.Namespace, backend: str) -> dict[str, Any]:
    """The same stream through ``bench_ingest.run`` (uvicorn, ``--workers``, 8 clients)."""
    import bench_ingest

    ns = SimpleNamespace(
        binds=args.users * args.binds_per_user,
        clients=args.users,
        workers=args.workers,
        scans=3,
        aps=12,
        p_error=args.p_error,
        error_model="floor",
        storage_only=False,
        method=None,
        local_binds=None,
        spaces=None,
        adjacent=args.rooms,
        no_hooks=False,
        env=args.env,
    )
    res = bench_ingest.run(ns, backend)
    out = _report(
        "api",
        backend,
        args,
        res["binds"],
        res["wall_s"],
        res["wrong_binds"],
        res["statuses"].get("rejected", 0),
        res["rejection_precision"],
        res["rejection_recall"],
    )
    out["binds_per_s"] = res["binds_per_s"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=["api", "in-process", "both"], default="both")
    ap.add_argument("--backend", choices=["sqlite", "postgres", "both"], default="both")
    ap.add_argument("--users", type=int, default=8)
    ap.add_argument("--binds-per-user", type=int, default=200)
    ap.add_argument("--rooms", type=int, default=4)
    ap.add_argument("--p-error", type=float, default=0.1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--env", action="append", metavar="KEY=VALUE")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    backends = ["sqlite", "postgres"] if args.backend == "both" else [args.backend]
    modes = ["in-process", "api"] if args.mode == "both" else [args.mode]
    out = [(in_process if m == "in-process" else api)(args, b) for m in modes for b in backends]
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
