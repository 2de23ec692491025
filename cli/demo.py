"""``make demo`` (``python -m cli.demo``): the service end to end on an embedded SQLite file.

1. migrates ``./oil.db`` (created if missing; an existing one is reused);
2. creates an admin and a user token;
3. starts uvicorn on 127.0.0.1:8000 in a thread (a busy port is a clear error);
4. generates the sample office building (``oil.sim.building``) and imports it through the
   admin endpoint with the SDK (a re-run re-imports: the plan version increases);
5. runs the organic deployment simulator (``oil.sim``: multi-wall RF, thesis device models,
   a few walking users, some of whose binds are erroneous) against the server through the
   SDK (:class:`cli.sim_server.ServerSink`): each user binds from its own simulated phone,
   prompted by the server's coverage; the server's filter accepts or rejects the binds.
   Bind ids are derived from the seed and the bind's rank, so a re-run replays them
   instead of storing them twice;
6. prints the binds with their (final) statuses, localizes a few fresh scans on the device,
   and keeps serving (the map at /ui/, docs at /docs) until Ctrl-C.

:func:`run_demo_steps` is steps 4-6 against any :class:`client.OilClient` (the test runs it
through the app's transport, without a port).
"""

from __future__ import annotations

import dataclasses
import threading
import time
import uuid
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

import click
import numpy as np

from client import Bind, ImportReport, OilClient, Reading, Scan

DEMO_BUILDING = "OIL Sample Office"
T_BASE = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)


@dataclass(frozen=True)
class SimulatedPhone:
    """A fresh scan of the simulated building's RF as one device model reports it (what
    :func:`cli.demo_device.localize_on_device` takes a scan with)."""

    rf: Any  # oil.sim.rf.RFModel
    device: Any  # oil.sim.devices.DeviceModel

    def scan(
        self, xy: tuple[float, float], level: int, t: datetime, rng: np.random.Generator
    ) -> Scan:
        from cli.sim_server import FREQUENCY, bssid

        ids, bands = self.rf.ap_ids, self.rf.ap_bands
        for _ in range(20):  # a scan can fail outright (scan_miss): take another
            true = self.rf.scans(np.asarray([xy], dtype=float), level, rng)
            row = self.device.observe(true, bands, rng)[0]
            seen = np.flatnonzero(~np.isnan(row))
            if seen.size:
                break
        return Scan(
            t, tuple(Reading(bssid(ids[j]), float(row[j]), FREQUENCY.get(bands[j])) for j in seen)
        )


@dataclass
class DemoSummary:
    building: str
    report: ImportReport
    floors: list[tuple[str, int, int]] = field(default_factory=list)  # name, level, spaces
    binds: list[Bind] = field(default_factory=list)  # final statuses
    truth: dict[uuid.UUID, dict] = field(default_factory=dict)  # the simulator's log entry
    users: list[tuple[str, str, str]] = field(default_factory=list)  # id, role, device
    device_fixes: list = field(default_factory=list)  # cli.demo_device.DeviceFix


def run_demo_steps(
    admin: OilClient,
    user: OilClient,
    *,
    seed: int = 0,
    n_binds: int = 30,
    n_users: int = 4,
    p_error: float = 0.25,
    building_name: str = DEMO_BUILDING,
) -> DemoSummary:
    """Import the generated building through the admin endpoint, then run the organic
    simulator against the server until ``n_binds`` binds were sent."""
    from cli.sim_server import ServerSink, run_against_server
    from oil.floorplan.geojson import dump_geojson
    from oil.sim.building import generate_office_building
    from oil.sim.devices import THESIS_DEVICES
    from oil.sim.organic import OrganicSimulation
    from oil.sim.rf import RFModel, place_access_points
    from oil.sim.users import make_users

    plan = generate_office_building(seed=seed, name=building_name)
    report = admin.import_floorplan(building_name, dump_geojson(plan), format="geojson")
    summary = DemoSummary(building=building_name, report=report)
    summary.floors = [(f.name, f.level, f.space_count) for f in user.floors(building_name)]

    rng = np.random.default_rng(seed)
    rf = RFModel(plan, place_access_points(plan, seed=seed), seed=seed)
    # everybody contributes (half active, half passive): a few dozen binds come quickly
    users = make_users(
        n_users, THESIS_DEVICES, rng, share_active=0.5, share_passive=0.5, p_error=p_error
    )
    summary.users = [(u.id, u.role, u.device.name) for u in users]
    sim = OrganicSimulation(plan, rf, users, seed=seed, scans_per_bind=5, p_spontaneous=0.2)
    sink = ServerSink(
        user,
        building_name,
        ap_bands=dict(zip(rf.ap_ids, rf.ap_bands, strict=True)),
        id_prefix=f"demo-{seed}",
        device_prefix=f"demo-{seed}",
        t0=T_BASE,
        limit=n_binds,
        resume=True,
    )
    try:
        log = run_against_server(sim, sink, steps=max(50, 40 * n_binds)) if n_binds else []
    finally:
        sink.close()
    status = sink.final_statuses()  # the filter may have revised earlier answers
    summary.binds = [dataclasses.replace(b, status=status[b.id]) for b in sink.binds]
    # ground truth of the binds this run sent (a re-run that walked differently is answered
    # with the first run's binds: their truth was the first run's)
    summary.truth = {
        sink.by_sim_id[x["bind_id"]].id: x
        for x in log
        if x["bind_id"] in sink.by_sim_id and sink.by_sim_id[x["bind_id"]].id not in sink.resumed
    }

    # On the device: prefetch what the phone hears, localize offline (cli/demo_device.py).
    from cli.demo_device import localize_on_device

    space_of = {s.name: (f, s) for f in plan.floors for s in f.spaces}
    accepted = [
        summary.truth[b.id]["space"] if b.id in summary.truth else b.space
        for b in summary.binds
        if b.status == "accepted"
    ]
    rooms = [space_of[s] for s in dict.fromkeys(accepted) if space_of[s][1].polygon is not None]
    phone = SimulatedPhone(rf, users[0].device if users else next(iter(THESIS_DEVICES.values())))
    summary.device_fixes = localize_on_device(user, phone, rooms, t0=T_BASE, rng=rng)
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
    roles = ", ".join(f"{u} {role} on a {dev}" for u, role, dev in summary.users)
    n_err = sum(t["erroneous"] for t in summary.truth.values())
    echo(
        f"binds      {len(summary.binds)} from the organic simulator through the SDK "
        f"({roles}); "
        + (
            f"{n_err} erroneous by construction"
            if summary.truth
            else "which were erroneous only the first run knew"
        )
        + (
            f" (of the {len(summary.truth)} whose ground truth this run knows)"
            if 0 < len(summary.truth) < len(summary.binds)
            else ""
        )
        + f"; {sum(b.replayed for b in summary.binds)} idempotent replays of an earlier run:"
    )
    for b in summary.binds:
        t = summary.truth.get(b.id, {})
        note = f"  erroneous (was in {t['space']})" if t.get("erroneous") else ""
        if t.get("walked_away"):
            note += "  walked away mid-bind"
        echo(
            f"  {b.id}  {t.get('user', ''):<4s}{b.space:<12s} {b.status:<9s} "
            f"{b.scan_count} scans" + ("  (replayed)" if b.replayed else "") + note
        )
    counts = {
        k: sum(b.status == k for b in summary.binds) for k in ("accepted", "rejected", "pending")
    }
    caught = sum(
        b.status == "rejected" and summary.truth.get(b.id, {}).get("erroneous", False)
        for b in summary.binds
    )
    echo(
        f"filter     {counts['accepted']} accepted, {counts['rejected']} rejected"
        + (f" ({caught} of them erroneous)" if summary.truth else "")
        + f", {counts['pending']} pending"
    )
    if summary.device_fixes:
        from cli.demo_device import describe

        echo("localize   on the device (prefetched fingerprints, no server round trip):")
        for fix in summary.device_fixes:
            echo(describe(fix))
    echo(f"server     {base_url}  —  map at {base_url}/ui/, API docs at {base_url}/docs")


def start_server(app, host: str = "127.0.0.1", port: int = 0):
    """uvicorn serving ``app`` in a daemon thread; ``port=0`` takes an ephemeral port.
    Returns the server, its thread and its base URL (with the port it got)."""
    import uvicorn

    from server.http_protocols import http_protocol

    config = uvicorn.Config(app, host=host, port=port, log_level="warning", http=http_protocol())
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, name="oil-uvicorn", daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise click.ClickException(f"the server did not start on {host}:{port}")
        time.sleep(0.05)
    bound = server.servers[0].sockets[0].getsockname()[1]
    return server, thread, f"http://{host}:{bound}"


@click.command()
@click.option("--database", default="oil.db", show_default=True, help="SQLite file.")
@click.option("--host", default="127.0.0.1", show_default=True)
@click.option("--port", default=8000, show_default=True, type=click.IntRange(1, 65535))
@click.option("--seed", default=0, show_default=True, help="Seed of the sample building.")
@click.option(
    "--binds",
    "n_binds",
    default=30,
    show_default=True,
    type=click.IntRange(0, 200),
    help="Simulated binds to send.",
)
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
    server, thread, base_url = start_server(app, host, port)
    click.echo(f"OIL demo: database {database} (SQLite), server {base_url}")
    click.echo(f"tokens     admin {admin_token}\n           user  {user_token}")
    click.echo(f"map        {base_url}/ui/  (log in with a token above; docs/ui.md)")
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
    main()
