"""Bind ingestion with concurrent clients against a real server (issue 5 target: >= 100 binds/s
sustained on SQLite and PostgreSQL, erroneous-bind filter and Voronoi updates included).

Run: .venv/bin/python bench/bench_ingest.py [--backend sqlite|postgres|both] [--binds 1500]
       [--clients 8] [--workers 2] [--scans 3] [--aps 12] [--p-error 0.1] [--no-hooks]
       [--error-model floor|building] [--spaces N] [--adjacent N]

Busy, adjacent rooms (issue 16): ``--adjacent 4 --binds 1600 --clients 8`` sends 8 users x
200 binds to 4 neighbouring rooms of one floor (a room and its 3 nearest accessible rooms,
by centroid), 10 % of them naming another of the 4 rooms.

Starts ``uvicorn server.main:app`` on 127.0.0.1 with a free port (``--workers`` processes)
on a fresh database (a temporary SQLite file, or a scratch PostgreSQL database
``oil_bench_ingest_<pid>`` on 127.0.0.1:5432, dropped afterwards), imports the generated
office building (3 floors, 81 spaces), then ``--clients`` threads, each its own
``OilClient`` (own device and user), upload ``--binds`` binds in total as fast as the server
takes them. Every bind carries ``--scans`` inline scans of the ``--aps`` strongest access
points of a log-distance model of the building (so the filter clusters real-looking
signals); with probability ``--p-error`` a bind names a random space of the floor
(``--error-model building``: of the building, so wrong-floor binds too).
Every bind runs the whole pipeline in its transaction: features, Algorithm 2 over the
space's binds with the neighbours' accepted binds, bounded re-examination, fingerprint
rebuild, incremental Voronoi. Prints sustained binds/s (after a warm-up tenth), latency
percentiles, errors, the final statuses and the server processes' CPU time per bind (the
figure that does not depend on what else the machine runs), and, to see where the
machine's CPU goes during the upload, the PostgreSQL processes' CPU per bind (every
``postgres`` process: run on an otherwise idle database server) and this benchmark client's
own. No assertions.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
from _scratch_postgres import scratch_postgres

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def pg_database() -> tuple[str, Callable[[], None]]:
    return scratch_postgres("oil_bench_ingest")


def wait_ready(url: str, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    import httpx

    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc.poll() is not None:
            raise RuntimeError(f"server exited with {proc.returncode}")
        try:
            if httpx.get(url + "/healthz", timeout=1.0).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    raise RuntimeError("server did not come up")


def process_cpu_s(root: int) -> float:
    """User + system CPU seconds of process ``root`` and its live descendants (Linux /proc)."""
    tick = os.sysconf("SC_CLK_TCK")
    stats: dict[int, tuple[int, float]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                f = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            stats[int(d.name)] = (int(f[1]), (int(f[11]) + int(f[12])) / tick)
    keep, frontier = {root}, [root]
    while frontier:
        p = frontier.pop()
        for pid, (ppid, _) in stats.items():
            if ppid == p and pid not in keep:
                keep.add(pid)
                frontier.append(pid)
    return sum(stats[p][1] for p in keep if p in stats)


def postgres_cpu_s() -> float:
    """User + system CPU seconds of the live ``postgres`` processes (server and backends;
    every database's, so run on an otherwise idle server). Linux /proc; 0 if none."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                head, tail = (d / "stat").read_text().rsplit(")", 1)
            except OSError:
                continue
            if head.partition("(")[2] == "postgres":
                f = tail.split()
                total += (int(f[11]) + int(f[12])) / tick
    return total


def _server_env(args: argparse.Namespace, db_url: str) -> dict[str, str]:
    """The server's environment: the database and the pipeline switches of the options."""
    env = {**os.environ, "OIL_DATABASE_URL": db_url, "OIL_MIGRATE_ON_START": "false"}
    if args.no_hooks:
        env["OIL_FILTER_ENABLED"] = "0"
    if args.storage_only:
        env["OIL_DERIVED_STATE"] = "0"
    if args.method:
        env["OIL_FILTER_METHOD"] = args.method
    if args.local_binds is not None:
        env["OIL_FILTER_LOCAL_BINDS"] = str(args.local_binds)
    for kv in args.env or ():
        key, _, value = kv.partition("=")
        env[key] = value
    return env


def _jobs(args: argparse.Namespace, plan: Any) -> tuple[list[tuple[Any, ...]], int]:
    """The binds to send: (claimed space, start, end, scans, id, wrong?), a share
    ``p_error`` of them claiming a wrong space (seeded); and the number of spaces bound."""
    from client import Reading, Scan
    from oil.sim.bind_stream import signals

    if args.adjacent:
        return _adjacent_jobs(args, plan)
    sig = signals(plan)
    names = [s.name for f in plan.floors for s in f.spaces if s.category.accessible]
    if args.spaces:  # busy rooms: every bind (and every wrong claim) among a few spaces
        names = names[:: max(1, len(names) // args.spaces)][: args.spaces]
    floor_of = {s.name: f.name for f in plan.floors for s in f.spaces}
    by_floor = {f.name: [s.name for s in f.spaces if s.name in names] or names for f in plan.floors}
    rng = np.random.default_rng(1)
    t0 = datetime(2026, 1, 5, tzinfo=UTC)
    jobs = []
    for k in range(args.binds):
        true = names[int(rng.integers(len(names)))]
        claim = true
        if rng.random() < args.p_error:
            pool = names if args.error_model == "building" else by_floor[floor_of[true]]
            claim = str(rng.choice(pool))
        top = sorted(sig[true].items(), key=lambda kv: -kv[1])[: args.aps]
        start = t0 + timedelta(seconds=10 * k)
        scans = [
            Scan(
                start + timedelta(seconds=j),
                tuple(
                    Reading(b, float(np.clip(v + rng.normal(0, 2), -100, -20)))
                    for b, v in top
                    if rng.random() > 0.1
                ),
            )
            for j in range(args.scans)
        ]
        jobs.append(
            (
                claim,
                start,
                start + timedelta(seconds=args.scans),
                scans,
                uuid.uuid4(),
                claim != true,
            )
        )
    return jobs, len(names)


def _adjacent_jobs(args: argparse.Namespace, plan: Any) -> tuple[list[tuple[Any, ...]], int]:
    """Busy, adjacent rooms: ``oil.sim.bind_stream.busy_adjacent_stream`` as jobs."""
    from client import Reading, Scan
    from oil.sim.bind_stream import busy_adjacent_stream

    stream = busy_adjacent_stream(
        plan,
        rooms=args.adjacent,
        users=args.clients,
        binds_per_user=args.binds // args.clients,
        p_error=args.p_error,
        scans=args.scans,
        aps=args.aps,
    )
    jobs = [
        (
            b.claimed,
            b.start,
            b.start + timedelta(seconds=b.seconds),
            [
                Scan(b.start + timedelta(seconds=j), tuple(Reading(m, v) for m, v in sc))
                for j, sc in enumerate(b.scans)
            ],
            uuid.uuid4(),
            b.wrong,
        )
        for b in stream
    ]
    return jobs, args.adjacent


def run(args: argparse.Namespace, backend: str) -> dict:
    import httpx

    from client import OilClient
    from oil.floorplan.geojson import dump_geojson
    from oil.sim.building import generate_office_building
    from server.auth import create_token
    from server.db import make_engine, make_sessionmaker, migrate

    tmp = tempfile.TemporaryDirectory()
    drop = None
    if backend == "sqlite":
        db_url = f"sqlite:///{tmp.name}/ingest.db"
    else:
        db_url, drop = pg_database()
    engine = make_engine(db_url)
    migrate(engine)
    with make_sessionmaker(engine)() as s:
        admin_t = create_token(s, name="admin", role="admin").token
        tokens = [create_token(s, name=f"u{i}", role="user").token for i in range(args.clients)]
    engine.dispose()
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    env = _server_env(args, db_url)
    cmd = [
        sys.executable,
        "-m",
        "uvicorn",
        "server.main:app",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        "--workers",
        str(args.workers),
        "--log-level",
        "warning",
        "--no-access-log",
    ]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env)
    try:
        wait_ready(base, proc)
        plan = generate_office_building(seed=0)
        with OilClient(base_url=base, token=admin_t) as admin:
            admin.import_floorplan("bench", dump_geojson(plan), format="geojson")
        jobs, n_spaces = _jobs(args, plan)
        lock = threading.Lock()
        next_job = [0]
        lat: list[tuple[float, float]] = []  # (finish time, latency)
        errors: list[str] = []

        def worker(i: int) -> None:
            with OilClient(
                base_url=base,
                token=tokens[i],
                device_id=f"dev-{i}",
                device_model="bench",
                timeout=60.0,
                max_retries=0,  # a 5xx is an error here, not a silent retry
            ) as c:
                while True:
                    with lock:
                        k = next_job[0]
                        next_job[0] += 1
                    if k >= len(jobs):
                        return
                    space, start, end, scans, bid, _wrong = jobs[k]
                    t = time.perf_counter()
                    try:
                        c.submit_bind(space, start, end, scans=scans, bind_id=bid, building="bench")
                    except Exception as exc:  # noqa: BLE001 - counted and reported
                        errors.append(repr(exc)[:200])
                    done = time.perf_counter()
                    lat.append((done, done - t))

        cpu0 = process_cpu_s(proc.pid)
        pg0 = postgres_cpu_s() if backend == "postgres" else 0.0
        client0 = time.process_time()
        t_start = time.perf_counter()
        threads = [threading.Thread(target=worker, args=(i,)) for i in range(args.clients)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        wall = time.perf_counter() - t_start
        cpu = process_cpu_s(proc.pid) - cpu0
        client_cpu = time.process_time() - client0
        pg_cpu = postgres_cpu_s() - pg0 if backend == "postgres" else 0.0
        load = os.getloadavg()[0]
        fin = np.array(sorted(x[0] for x in lat)) - t_start
        warm = max(1, len(fin) // 10)
        sustained = (len(fin) - warm) / (fin[-1] - fin[warm - 1]) if len(fin) > warm else 0.0
        lat_ms = np.array([x[1] for x in lat]) * 1000
        with httpx.Client(base_url=base, headers={"Authorization": f"Bearer {admin_t}"}) as h:
            fp = h.get("/v1/fingerprints", params={"building": "bench"}).json()
            cov = [
                h.get(f"/v1/buildings/bench/floors/{f.name}/coverage").json() for f in plan.floors
            ]
        engine = make_engine(db_url)
        from sqlalchemy import func, select

        from server.models import BindRow

        with make_sessionmaker(engine)() as s:
            st = dict(
                s.execute(select(BindRow.status, func.count()).group_by(BindRow.status)).all()
            )
            status_of = {
                str(u): v for u, v in s.execute(select(BindRow.client_uuid, BindRow.status))
            }
        engine.dispose()
        wrong = np.array([j[5] for j in jobs])
        rejected = np.array([status_of.get(str(j[4])) == "rejected" for j in jobs])
        tp = int((wrong & rejected).sum())
        precision = tp / max(int(rejected.sum()), 1)
        recall = tp / max(int(wrong.sum()), 1)
        res = {
            "backend": backend,
            "binds": args.binds,
            "clients": args.clients,
            "workers": args.workers,
            "hooks": not args.no_hooks,
            "wall_s": wall,
            "binds_per_s": args.binds / wall,
            "sustained_binds_per_s": sustained,
            "latency_ms_median": float(np.median(lat_ms)),
            "latency_ms_p95": float(np.percentile(lat_ms, 95)),
            "errors": len(errors),
            "statuses": st,
            "filter_method": env.get("OIL_FILTER_METHOD", "contrast (server default)"),
            "filter_local_binds": env.get("OIL_FILTER_LOCAL_BINDS", "server default"),
            "filter_max_space_binds": env.get("OIL_FILTER_MAX_SPACE_BINDS", "server default"),
            "spaces": n_spaces,
            "error_model": args.error_model,
            "wrong_binds": int(wrong.sum()),
            "rejection_precision": precision,
            "rejection_recall": recall,
            "fingerprinted_spaces": len(fp["spaces"]),
            "fingerprint_version": fp["version"],
            "coverage": [round(c["coverage"], 3) for c in cov],
            "server_cpu_s": cpu,
            "server_cpu_ms_per_bind": 1000 * cpu / args.binds,
            "binds_per_server_cpu_s": args.binds / cpu if cpu else None,
            "client_cpu_ms_per_bind": 1000 * client_cpu / args.binds,
            "postgres_cpu_ms_per_bind": 1000 * pg_cpu / args.binds,
            "load_avg_1m": load,
        }
        print(
            f"{backend:8s} "
            + (
                "storage only "
                if args.storage_only
                else f"filter+voronoi={'on ' if not args.no_hooks else 'off'} "
            )
            + f"{args.clients} clients, {args.workers} workers: {args.binds} binds in {wall:6.2f} s"
            f" = {res['binds_per_s']:6.1f} binds/s (sustained {sustained:6.1f}/s) | latency "
            f"median {res['latency_ms_median']:6.1f} ms, p95 {res['latency_ms_p95']:6.1f} ms | "
            f"errors {len(errors)} | statuses {st} (filter {res['filter_method']}: rejection "
            f"precision {precision:.2f}, recall {recall:.2f}) | {len(fp['spaces'])} "
            f"fingerprints at v{fp['version']} | coverage {res['coverage']} | server CPU "
            f"{res['server_cpu_ms_per_bind']:.1f} ms/bind "
            f"(= {res['binds_per_server_cpu_s'] or 0:.0f}"
            f" binds per CPU-second; PostgreSQL's own processes not counted) | "
            + (
                f"PostgreSQL CPU {res['postgres_cpu_ms_per_bind']:.1f} ms/bind | "
                if backend == "postgres"
                else ""
            )
            + "bench client CPU "
            f"{res['client_cpu_ms_per_bind']:.1f} ms/bind | load {load:.1f}",
            flush=True,
        )
        if errors:
            print("  first errors:", errors[:3])
        return res
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
        tmp.cleanup()
        if drop:
            drop()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", choices=["sqlite", "postgres", "both"], default="both")
    ap.add_argument("--binds", type=int, default=1500)
    ap.add_argument("--clients", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scans", type=int, default=3)
    ap.add_argument("--aps", type=int, default=12)
    ap.add_argument("--p-error", type=float, default=0.1)
    ap.add_argument(
        "--error-model",
        choices=["floor", "building"],
        default="floor",
        help="a wrong bind names a random space of the true floor (default) or of the building",
    )
    ap.add_argument(
        "--storage-only",
        action="store_true",
        help="OIL_DERIVED_STATE=0: no pipeline at all (the storage baseline)",
    )
    ap.add_argument(
        "--method",
        choices=["thesis", "contrast"],
        default=None,
        help="OIL_FILTER_METHOD for the server (default: the server's default)",
    )
    ap.add_argument(
        "--local-binds",
        type=int,
        default=None,
        help="OIL_FILTER_LOCAL_BINDS for the server (0: off; default: the server's default)",
    )
    ap.add_argument(
        "--spaces",
        type=int,
        default=None,
        help="bind to this many spaces only, spread over the floors (busy rooms: with "
        "OIL_FILTER_MAX_SPACE_BINDS the filter's window; default: every accessible space)",
    )
    ap.add_argument(
        "--adjacent",
        type=int,
        default=None,
        help="bind to this many neighbouring rooms of one floor only; a wrong bind names "
        "another of them (busy, adjacent rooms)",
    )
    ap.add_argument(
        "--no-hooks",
        action="store_true",
        help="OIL_FILTER_ENABLED=0: accept every bind (still fingerprints, Voronoi)",
    )
    ap.add_argument(
        "--env",
        action="append",
        metavar="KEY=VALUE",
        help="an extra server environment variable (e.g. OIL_FILTER_MARGIN=4); repeatable",
    )
    ap.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    args = ap.parse_args()
    out = [
        run(args, b) for b in (["sqlite", "postgres"] if args.backend == "both" else [args.backend])
    ]
    if args.json:
        import json

        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
