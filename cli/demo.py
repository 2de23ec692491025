"""``make demo`` (``python -m cli.demo``): the service end to end on an embedded SQLite file.

1. migrates ``./oil.db`` (created if missing; an existing one is reused);
2. creates an admin and a user token;
3. starts uvicorn on 127.0.0.1:8000 in a thread (a busy port is a clear error);
4. generates the sample office building (``oil.sim.building``) and imports it through the
   admin endpoint with the SDK (a re-run re-imports: the plan version increases);
5. uploads a few simulated binds through the SDK — simple simulated scans: access points
   along the corridors, log-distance path loss at the bound space's centroid (a later issue
   replaces this with the organic simulator); bind ids are derived from the seed, so a re-run
   replays them idempotently instead of storing them twice;
6. prints what happened and keeps serving (docs at /docs) until Ctrl-C.

:func:`run_demo_steps` is steps 4-5 against any :class:`client.OilClient` (the test runs it
through the app's transport, without a port).
"""

from __future__ import annotations

import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta

import click
import numpy as np

from client import Bind, ImportReport, OilClient, Reading, Scan
from oil.floorplan.model import Building, SpaceCategory

DEMO_BUILDING = "OIL Sample Office"
T_BASE = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)
_NS = uuid.UUID("0b1d5c1e-0000-4000-8000-0000000000d1")


@dataclass(frozen=True, slots=True)
class LogDistanceAPs:
    """Access points with log-distance path loss: RSSI = P0 - 10 n log10(d) - F |Δlevel|."""

    xy: np.ndarray  # (n, 2) metres
    level: np.ndarray  # (n,)
    bssids: tuple[str, ...]
    p0: float = -40.0  # dBm at 1 m
    exponent: float = 3.0
    floor_loss: float = 15.0  # dB per floor
    noise_db: float = 3.0
    floor_dbm: float = -95.0  # not reported below

    def scan(
        self, xy: tuple[float, float], level: int, t: datetime, rng: np.random.Generator
    ) -> Scan:
        d = np.maximum(np.hypot(*(self.xy - np.asarray(xy)).T), 1.0)
        rssi = (
            self.p0
            - 10 * self.exponent * np.log10(d)
            - self.floor_loss * np.abs(self.level - level)
            + rng.normal(0.0, self.noise_db, len(d))
        )
        seen = np.flatnonzero(rssi >= self.floor_dbm)
        if seen.size == 0:
            seen = np.array([int(np.argmax(rssi))])
        rssi = np.clip(np.round(rssi), -120, 0)
        return Scan(
            t, tuple(Reading(self.bssids[i], float(rssi[i]), 2412 + 5 * (i % 11)) for i in seen)
        )


def place_aps(building: Building, *, spacing: float = 10.0) -> LogDistanceAPs:
    """APs at the centroids of corridor and common spaces, thinned to ~``spacing`` m."""
    xy, level = [], []
    for floor in building.floors:
        for s in floor.spaces:
            if s.category in (SpaceCategory.CORRIDOR, SpaceCategory.COMMON):
                p = np.asarray(s.centroid)
                if all(
                    np.hypot(*(p - q)) >= spacing
                    for q, lv in zip(xy, level, strict=True)
                    if lv == floor.level
                ):
                    xy.append(p)
                    level.append(floor.level)
    bssids = tuple(f"0a:11:{i // 256:02x}:{i % 256:02x}:00:01" for i in range(len(xy)))
    return LogDistanceAPs(
        np.asarray(xy, dtype=float).reshape(-1, 2), np.asarray(level, dtype=int), bssids
    )


@dataclass
class DemoSummary:
    building: str
    report: ImportReport
    floors: list[tuple[str, int, int]] = field(default_factory=list)  # name, level, spaces
    binds: list[Bind] = field(default_factory=list)
    device_fixes: list = field(default_factory=list)  # cli.demo_device.DeviceFix


def run_demo_steps(
    admin: OilClient,
    user: OilClient,
    *,
    seed: int = 0,
    n_binds: int = 6,
    building_name: str = DEMO_BUILDING,
) -> DemoSummary:
    """Import the generated building through the admin endpoint, then upload binds."""
    from oil.floorplan.geojson import dump_geojson
    from oil.sim.building import generate_office_building

    plan = generate_office_building(seed=seed, name=building_name)
    report = admin.import_floorplan(building_name, dump_geojson(plan), format="geojson")
    summary = DemoSummary(building=building_name, report=report)
    summary.floors = [(f.name, f.level, f.space_count) for f in user.floors(building_name)]

    aps = place_aps(plan)
    rng = np.random.default_rng(seed)
    rooms = [
        (f, s)
        for f in plan.floors
        for s in f.spaces
        if s.category in (SpaceCategory.ROOM, SpaceCategory.COMMON) and s.polygon is not None
    ]
    picks = rng.choice(len(rooms), size=min(n_binds, len(rooms)), replace=False)
    for k, idx in enumerate(picks):
        floor, space = rooms[int(idx)]
        start = T_BASE + timedelta(minutes=10 * k)
        end = start + timedelta(seconds=40)
        scans = [
            aps.scan(space.centroid, floor.level, start + timedelta(seconds=10 * j), rng)
            for j in range(5)
        ]
        bind_id = uuid.uuid5(_NS, f"demo-{seed}-{k}")
        if k % 2:  # upload first, then bind by interval (the device's scans in [start, end])
            try:
                user.get_bind(bind_id)  # a re-run: don't upload the scans twice
            except Exception:  # noqa: BLE001 - NotFoundError on a first run
                user.upload_scans(scans)
            bind = user.bind(space.name, start, end, bind_id=bind_id, building=building_name)
        else:
            bind = user.bind(
                space.name, start, end, scans=scans, bind_id=bind_id, building=building_name
            )
        summary.binds.append(bind)
    # On the device: prefetch what the phone hears, localize offline (cli/demo_device.py).
    from cli.demo_device import localize_on_device

    bound = [rooms[int(i)] for i in picks]
    summary.device_fixes = localize_on_device(user, aps, bound, t0=T_BASE, rng=rng)
    return summary


def print_summary(summary: DemoSummary, *, base_url: str, echo=click.echo) -> None:
    r = summary.report
    counts: dict[str, int] = {}
    for i in r.issues:
        counts[i.severity] = counts.get(i.severity, 0) + 1
    echo(
        f"building   {summary.building!r}: plan version {r.plan_version}, {r.floors} floors, "
        f"{r.spaces} spaces, {r.portals} portals; repair report: "
        + (", ".join(f"{n} {s}" for s, n in sorted(counts.items())) or "clean")
    )
    for name, level, n in summary.floors:
        echo(f"  floor {name!r} (level {level}): {n} spaces")
    echo(
        f"binds      {len(summary.binds)} uploaded through the SDK "
        f"({sum(b.replayed for b in summary.binds)} idempotent replays of an earlier run):"
    )
    for b in summary.binds:
        echo(
            f"  {b.id}  {b.space:<12s} {b.status:<9s} {b.scan_count} scans"
            + ("  (replayed)" if b.replayed else "")
        )
    if summary.device_fixes:
        from cli.demo_device import describe

        echo("localize   on the device (prefetched fingerprints, no server round trip):")
        for fix in summary.device_fixes:
            echo(describe(fix))
    echo(f"server     {base_url}  —  API docs at {base_url}/docs")


def _start_server(app, host: str, port: int):
    import uvicorn

    config = uvicorn.Config(app, host=host, port=port, log_level="warning")
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, name="oil-uvicorn", daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise click.ClickException(f"the server did not start on {host}:{port}")
        time.sleep(0.05)
    return server, thread


@click.command()
@click.option("--database", default="oil.db", show_default=True, help="SQLite file.")
@click.option("--host", default="127.0.0.1", show_default=True)
@click.option("--port", default=8000, show_default=True, type=click.IntRange(1, 65535))
@click.option("--seed", default=0, show_default=True, help="Seed of the sample building.")
@click.option("--binds", "n_binds", default=6, show_default=True, type=click.IntRange(0, 100))
@click.option("--no-wait", is_flag=True, help="Stop after the demo steps (do not keep serving).")
def demo(database: str, host: str, port: int, seed: int, n_binds: int, no_wait: bool) -> None:
    """Run the OIL demo on an embedded SQLite database."""
    from cli.serve import migrate_or_fail, port_in_use
    from server.auth import create_token
    from server.main import create_app
    from server.settings import Settings

    if port_in_use(host, port):
        raise click.ClickException(
            f"port {port} on {host} is already in use (another `make demo` or `oil serve`?); "
            f"stop it, or run `python -m cli.demo --port {port + 1}`"
        )
    url = f"sqlite:///{database}"
    settings = Settings(database_url=url)
    migrate_or_fail(url)
    app = create_app(settings)
    with app.state.sessionmaker() as session:
        admin_token = create_token(session, name="demo-admin", role="admin").token
        user_token = create_token(session, name="demo-user", role="user").token
    base_url = f"http://{host}:{port}"
    server, thread = _start_server(app, host, port)
    click.echo(f"OIL demo: database {database} (SQLite), server {base_url}")
    click.echo(f"tokens     admin {admin_token}\n           user  {user_token}")
    try:
        with (
            OilClient(base_url=base_url, token=admin_token) as admin_client,
            OilClient(
                base_url=base_url,
                token=user_token,
                device_id=f"demo-phone-{seed}",
                device_model="simulated",
            ) as user_client,
        ):
            summary = run_demo_steps(admin_client, user_client, seed=seed, n_binds=n_binds)
        print_summary(summary, base_url=base_url)
        if no_wait:
            return
        click.echo("serving until Ctrl-C ...")
        while thread.is_alive():
            thread.join(0.5)
    except KeyboardInterrupt:
        click.echo("\nstopping")
    finally:
        server.should_exit = True
        thread.join(10)


def main() -> None:
    demo(prog_name="python -m cli.demo")


if __name__ == "__main__":
    sys.exit(main())
