"""What a bearer-token lookup costs a request (figures, not asserts).

Run: .venv/bin/python bench/bench_auth.py [--requests 2000] [--backend sqlite|postgres|both]
       [--touch-seconds S]

Through the real app (in-process ASGI test client, no network), on a temp SQLite file or a
scratch PostgreSQL database: ``GET /healthz`` (no token: the request floor) and
``GET /v1/me`` (one token lookup and the user's devices), each timed over ``--requests``
requests after a warm-up; prints the median and p95 per request, the difference
(``/v1/me`` - ``/healthz``: the token lookup and the endpoint's read) and the process
CPU per request, the SQL statements per ``/v1/me`` and how many wrote a token's last use,
and ``authenticate()`` alone (the lookup in a read session, rolled back
each time as a request's session is; ``5 x --requests`` calls). ``--touch-seconds``:
``OIL_TOKEN_TOUCH_SECONDS`` (0: a write on every request, to see what the throttle saves;
ignored by code without it). Runs on the code before tokens had a lifetime too (it uses
only ``create_token(name=, role=)`` and ``authenticate``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _scratch_postgres import scratch_postgres  # noqa: E402


def _timed(get: Callable[[], object], n: int) -> tuple[float, float, float]:
    """(median ms, p95 ms, CPU ms) per call over ``n`` calls."""
    times = []
    cpu0 = time.process_time()
    for _ in range(n):
        t0 = time.perf_counter()
        get()
        times.append((time.perf_counter() - t0) * 1000)
    cpu = (time.process_time() - cpu0) * 1000 / n
    times.sort()
    return statistics.median(times), times[int(0.95 * (n - 1))], cpu


def run(backend: str, n: int, touch: float | None) -> None:
    from fastapi.testclient import TestClient
    from sqlalchemy import event

    from server.auth import authenticate, create_token
    from server.main import create_app
    from server.settings import Settings

    tmp = tempfile.TemporaryDirectory()
    drop = None
    url = f"sqlite:///{tmp.name}/bench.db"
    if backend == "postgres":
        url, drop = scratch_postgres("oil_bench_auth")
    try:
        extra = {} if touch is None else {"token_touch_seconds": touch}
        try:
            settings = Settings(database_url=url, derived_state=False, **extra)
        except Exception:  # noqa: BLE001 - code before OIL_TOKEN_TOUCH_SECONDS
            settings = Settings(database_url=url, derived_state=False)
        app = create_app(settings)
        with TestClient(app) as client:
            with app.state.sessionmaker() as s:
                token = create_token(s, name="bench", role="user").token
            headers = {"Authorization": f"Bearer {token}"}
            assert client.get("/v1/me", headers=headers).status_code == 200
            for _ in range(200):  # warm-up
                client.get("/healthz")
                client.get("/v1/me", headers=headers)
            statements: list[str] = []
            for engine in {app.state.engine, app.state.read_engine}:
                event.listen(engine, "before_cursor_execute", lambda *a: statements.append(a[2]))
            h = _timed(lambda: client.get("/healthz"), n)
            m = _timed(lambda: client.get("/v1/me", headers=headers), n)
            writes = sum(q.lstrip().upper().startswith("UPDATE API_TOKENS") for q in statements)
            with app.state.read_sessionmaker() as s:
                lookup = _timed(lambda: (authenticate(s, token), s.rollback()), 5 * n)
        app.state.engine.dispose()
        print(
            f"{backend:8s} /healthz median {h[0]:.3f} ms p95 {h[1]:.3f} cpu {h[2]:.3f} | "
            f"/v1/me median {m[0]:.3f} ms p95 {m[1]:.3f} cpu {m[2]:.3f} | "
            f"difference median {m[0] - h[0]:.3f} ms | "
            f"statements per /v1/me {len(statements) / n:.2f}, token writes {writes} | "
            f"authenticate() alone median {lookup[0] * 1000:.0f} us cpu {lookup[2] * 1000:.0f} us"
        )
    finally:
        if drop is not None:
            drop()
        tmp.cleanup()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--requests", type=int, default=2000)
    ap.add_argument("--backend", choices=["sqlite", "postgres", "both"], default="both")
    ap.add_argument("--touch-seconds", type=float, default=None)
    args = ap.parse_args()
    import server.auth

    print(f"server.auth from {server.auth.__file__}")
    for backend in ["sqlite", "postgres"] if args.backend == "both" else [args.backend]:
        run(backend, args.requests, args.touch_seconds)


if __name__ == "__main__":
    main()
