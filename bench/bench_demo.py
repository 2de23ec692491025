"""The demo's steps (import, 24 simulated binds, device fixes) timed on SQLite, in-process.

Run: .venv/bin/python bench/bench_demo.py [--binds 24 --repeat 2]

The same steps as ``make demo`` and tests/server/test_demo.py, against a temporary
database through the app's test transport (no port). Prints wall-clock and process CPU
seconds per run (the first run imports the plan, later runs re-import it); no assertions:
timing on shared cores belongs here, not in a test.
"""

from __future__ import annotations

import argparse
import tempfile
import time


def run(n_binds: int, repeat: int) -> None:
    from fastapi.testclient import TestClient

    from cli.demo import run_demo_steps
    from client import OilClient
    from server.auth import create_token
    from server.main import create_app
    from server.settings import Settings

    with tempfile.TemporaryDirectory() as tmp:
        app = create_app(Settings(database_url=f"sqlite:///{tmp}/demo.db"))
        with TestClient(app) as tc:
            with app.state.sessionmaker() as s:
                admin_t = create_token(s, name="a", role="admin").token
                user_t = create_token(s, name="u", role="user").token
            admin = OilClient(base_url="http://testserver", token=admin_t, transport=tc._transport)
            user = OilClient(
                base_url="http://testserver",
                token=user_t,
                transport=tc._transport,
                device_id="demo-phone",
                device_model="sim",
            )
            for k in range(repeat):
                wall, cpu = time.perf_counter(), time.process_time()
                res = run_demo_steps(admin, user, seed=3, n_binds=n_binds)
                wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
                print(
                    f"run {k + 1}: {len(res.binds)} binds, plan v{res.report.plan_version}: "
                    f"{wall:.2f} s wall, {cpu:.2f} s CPU"
                )
        app.state.engine.dispose()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--binds", type=int, default=24)
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args()
    run(a.binds, a.repeat)


if __name__ == "__main__":
    main()
