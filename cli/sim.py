"""``oil sim``: simulators.

``building`` writes the deterministic sample office building as thesis XML and/or OIL
GeoJSON and prints a summary; ``organic`` simulates an organic deployment (chapter 3) in
process or against a running server; ``imu`` writes simulated IMU logs with motion labels
(chapter 6).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from cli.options import (
    check_client_options,
    json_option,
    png_option,
    progress_bar,
    seed_option,
    write_json,
    write_output,
    write_png,
)

if TYPE_CHECKING:
    from oil.floorplan.model import Building


@click.group("sim")
def sim() -> None:
    """Simulators: buildings, organic deployments, IMU signals."""


def summarize(building: Building) -> dict[str, Any]:
    """Counts of floors, spaces per category/type and portals per kind."""
    spaces = list(building.spaces().values())
    portals = building.portals()
    return {
        "building": building.name,
        "floors": [
            {
                "name": f.name,
                "level": f.level,
                "elevation": f.elevation,
                "spaces": len(f.spaces),
                "portals": len(f.portals),
            }
            for f in building.floors
        ],
        "spaces": len(spaces),
        "categories": dict(sorted(Counter(s.category.value for s in spaces).items())),
        "types": dict(sorted(Counter(s.type_code for s in spaces).items())),
        "portals": len(portals),
        "portal_kinds": dict(sorted(Counter(p.kind.value for p in portals).items())),
        "area_m2": round(sum(s.polygon.area for s in spaces if s.polygon is not None), 2),
    }


def _write(path: Path, data: bytes) -> None:
    write_output(path, data)


#: Figure 7-6's colours by category.
CATEGORY_COLOURS = {
    "room": "#7fc97f",
    "common": "#fdd866",
    "corridor": "#bdbdbd",
    "vertical": "#6baed6",
    "inaccessible": "#525252",
    "other": "#f0f0f0",
}


def plot_building(building: Building, path: Path) -> None:
    """One panel per floor: spaces coloured by category (Figure 7-6), doors as dark-green
    dots, implicit portals as light-green segments, vertical portals as blue triangles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from oil.floorplan.validation import portal_points

    n = len(building.floors)
    fig, axes = plt.subplots(n, 1, figsize=(12, 3.2 * n), squeeze=False)
    spaces = building.spaces()
    for ax, fl in zip(axes[:, 0], reversed(building.floors), strict=True):
        for s in fl.spaces:
            if s.polygon is None:
                continue
            x, y = s.polygon.exterior.xy
            ax.fill(x, y, color=CATEGORY_COLOURS[s.category.value], ec="k", lw=0.6)
            ax.text(*s.centroid, f"{s.name}\n{s.type_code}", ha="center", va="center", fontsize=5)
        for p in fl.portals:
            src = spaces[p.source]
            if p.is_vertical:
                m = "^" if p.direction is not None and p.direction.value == "up" else "v"
                ax.plot(*src.centroid, m, color="#08519c", ms=5)
                continue
            pts = portal_points(src, p)
            if pts is None:
                continue
            if len(pts) == 1:
                ax.plot(*pts[0], "o", color="#006d2c", ms=3)
            else:
                ax.plot(*np.asarray(pts).T, "-", color="#a1d99b", lw=3)
        ax.set_title(
            f"{building.name} — {fl.name} (level {fl.level}, {fl.elevation:g} m)", fontsize=9
        )
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)", fontsize=7)
        ax.set_ylabel("y (m)", fontsize=7)
        ax.tick_params(labelsize=6)
    fig.tight_layout()
    write_png(path, fig, dpi=150)


@sim.command("building")
@seed_option()
@click.option("--floors", type=click.IntRange(1, 200), default=3, show_default=True)
@click.option(
    "--rooms-per-side",
    type=click.IntRange(1, 500),
    default=6,
    show_default=True,
    help="Rooms on each side of the corridor, per floor.",
)
@click.option(
    "--stairwells",
    type=click.IntRange(1, 2),
    default=1,
    show_default=True,
    help="2 adds a second stairwell (and a pantry) at the corridor's east end.",
)
@click.option("--name", default="OIL Sample Office", show_default=True, help="Building name.")
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Output directory (created if missing).",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["xml", "geojson", "both"]),
    default="both",
    show_default=True,
)
@click.option(
    "--units",
    type=click.Choice(["m", "ft"]),
    default="m",
    show_default=True,
    help="Units of the thesis XML output (GeoJSON is always metres).",
)
@json_option(help="Also write the summary as JSON here.")
@click.option(
    "--png",
    "png_out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also draw the floors (coloured by category) to this PNG.",
)
def building(
    seed: int,
    floors: int,
    rooms_per_side: int,
    stairwells: int,
    name: str,
    out_dir: Path,
    fmt: str,
    units: str,
    json_out: Path | None,
    png_out: Path | None,
) -> None:
    """Generate the sample office building (deterministic from --seed)."""
    from oil.floorplan.geojson import dumps_geojson
    from oil.floorplan.thesis_xml import dump_thesis_xml
    from oil.sim.building import generate_office_building

    b = generate_office_building(
        seed=seed, floors=floors, rooms_per_side=rooms_per_side, name=name, stairwells=stairwells
    )
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise click.ClickException(f"cannot create {out_dir}: {exc}") from None
    written = []
    if fmt in ("xml", "both"):
        p = out_dir / "building.xml"
        _write(p, dump_thesis_xml(b, units=units))
        written.append(p)
    if fmt in ("geojson", "both"):
        p = out_dir / "building.geojson"
        _write(p, dumps_geojson(b, indent=1))
        written.append(p)
    summary = summarize(b) | {"seed": seed, "files": [str(p) for p in written]}
    click.echo(
        f"{b.name}: {len(b.floors)} floors, {summary['spaces']} spaces, "
        f"{summary['portals']} portals, {summary['area_m2']} m2 (seed {seed})"
    )
    for f in summary["floors"]:
        click.echo(
            f"  {f['name']} level {f['level']} elevation {f['elevation']:g} m: "
            f"{f['spaces']} spaces, {f['portals']} portals"
        )
    click.echo("  categories: " + ", ".join(f"{k} {v}" for k, v in summary["categories"].items()))
    click.echo("  portals: " + ", ".join(f"{k} {v}" for k, v in summary["portal_kinds"].items()))
    for p in written:
        click.echo(f"wrote {p}")
    write_json(json_out, summary)
    if png_out is not None:
        try:
            plot_building(b, png_out)
        except OSError as exc:
            raise click.ClickException(f"cannot write {png_out}: {exc}") from None
        click.echo(f"wrote {png_out}")


@sim.command("organic")
@seed_option()
@click.option("--floors", default=3, show_default=True)
@click.option("--rooms-per-side", default=8, show_default=True)
@click.option("--users", "n_users", default=12, show_default=True)
@click.option("--steps", default=300, show_default=True)
@click.option("--p-error", type=click.FloatRange(0, 1), default=0.1, show_default=True)
@click.option(
    "--method", type=click.Choice(["thesis", "contrast"]), default="contrast", show_default=True
)
@click.option("--prompting", is_flag=True, help="Run only Fig. 3-6 (grid floor prompting).")
@click.option("--runs", default=300, show_default=True, help="Fig. 3-6 runs per policy.")
@click.option("--grid", default=100, show_default=True, help="Fig. 3-6 grid size.")
@json_option(required=True)
@png_option()
@click.option(
    "--server",
    default=None,
    help="Run against this OIL server (URL) through the client SDK, not in process.",
)
@click.option("--token", default=None, envvar="OIL_TOKEN", help="With --server: a user token.")
@click.option(
    "--building",
    "building_name",
    default=None,
    help="With --server: the building to bind in (must exist unless --admin-token).",
)
@click.option(
    "--admin-token",
    default=None,
    envvar="OIL_ADMIN_TOKEN",
    help="With --server: import the generated building as --building first.",
)
@click.option(
    "--max-binds",
    default=None,
    type=click.IntRange(1),
    help="With --server: stop after this many binds.",
)
def sim_organic(
    seed,
    floors,
    rooms_per_side,
    n_users,
    steps,
    p_error,
    method,
    prompting,
    runs,
    grid,
    json_out,
    png_dir,
    server,
    token,
    building_name,
    admin_token,
    max_binds,
) -> None:
    """Simulate an organic deployment in process, or against a running server with --server
    (or, with --prompting, Figure 3-6)."""
    from oil.eval.organic import plot_results

    if prompting:
        result = _prompting(runs, grid, seed)
    else:
        if floors < 1 or n_users < 1 or steps < 1:
            raise click.UsageError("--floors, --users and --steps must be >= 1")
        size = {"seed": seed, "floors": floors, "rooms_per_side": rooms_per_side}
        size |= {"n_users": n_users, "steps": steps, "p_error": p_error}
        if server is not None:
            result = _on_server(server, token, building_name, admin_token, max_binds, size)
        else:
            result = _in_process(method, **size)
    if png_dir:
        result["png"] = [str(x) for x in plot_results(result, png_dir)]
    write_json(json_out, result)


def _prompting(runs: int, grid: int, seed: int) -> dict[str, Any]:
    """Fig. 3-6 alone: prompts to 80 % coverage of each prompting policy."""
    from oil.sim.organic import prompting_curves

    if runs < 1 or grid < 2:
        raise click.UsageError("--runs must be >= 1 and --grid >= 2")
    with progress_bar("Fig. 3-6 prompting", 4 * runs) as step:
        pr = prompting_curves(runs, grid, seed=seed, progress=step)
    for k, v in pr["prompts_to_80pct_coverage"].items():
        click.echo(f"{k}: {v if v is None else round(v)} prompts to 80 % coverage")
    return {"prompting": pr, "prompts_to_80pct_coverage": pr["prompts_to_80pct_coverage"]}


def _on_server(
    server: str,
    token: str | None,
    building_name: str | None,
    admin_token: str | None,
    max_binds: int | None,
    size: dict[str, Any],
) -> dict[str, Any]:
    """The deployment against a running server through the client SDK."""
    if not token or not building_name:
        raise click.UsageError("--server needs --token and --building")
    check_client_options(server, token, admin_token)
    from cli.sim_server import simulate_on_server
    from client import OilError

    try:
        with progress_bar(f"simulating against {server}", size["steps"]) as step:
            result = simulate_on_server(
                server=server,
                token=token,
                building=building_name,
                admin_token=admin_token,
                limit=max_binds,
                progress=step,
                **size,
            )
    except OilError as e:
        raise click.ClickException(f"{server}: {e}") from e
    click.echo(
        f"{result['binds']} binds ({result['replayed']} replayed), "
        f"{result['erroneous']} of {result['evaluated']} with this run's ground truth "
        f"erroneous, statuses {result['statuses']}, precision "
        f"{result['precision']:.3f} recall {result['recall']:.3f}; "
        f"coverage {result['coverage']}"
    )
    return result


def _in_process(method: str, **size: Any) -> dict[str, Any]:
    """The deployment in process (:func:`oil.sim.organic.simulate_deployment`)."""
    from oil.sim.organic import simulate_deployment

    with progress_bar("simulating", size["steps"]) as step:
        result = simulate_deployment(method=method, progress=step, **size)
    click.echo(
        f"{result['binds']} binds, {result['erroneous']} erroneous, precision "
        f"{result['precision']:.3f} recall {result['recall']:.3f}; coverage {result['coverage']}"
    )
    return result


@sim.command("imu")
@seed_option()
@click.option("--out", type=click.Path(path_type=Path), required=True, help="Output directory.")
@click.option("--n", "n_logs", default=10, show_default=True, help="Number of logs.")
@click.option("--duration", default=180.0, show_default=True, help="Seconds per log.")
@click.option(
    "--compare/--no-compare",
    default=True,
    show_default=True,
    help="Compare signal statistics with HAPT and the mall traces if present.",
)
@json_option()
def sim_imu(seed, out, n_logs, duration, compare, json_out):
    """Simulate IMU logs (acc, gyro, mag, baro) with motion labels for the full vocabulary."""
    import numpy as np

    from oil.datasets import hapt_file, ilc_site
    from oil.motion.labels import write_intervals
    from oil.motion.sensor_log import write_csv
    from oil.sim.imu import simulate_many, statistics

    if n_logs < 1 or duration <= 10:
        raise click.UsageError("--n must be >= 1 and --duration > 10 s")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise click.ClickException(f"cannot create {out}: {exc}") from None
    recs = simulate_many(n_logs, seed, duration)
    for i, r in enumerate(recs):
        write_csv(r.log, out / f"sim-{i:03d}.csv")
        write_intervals(list(r.segments), out / f"sim-{i:03d}.labels.csv")
    click.echo(f"wrote {n_logs} logs to {out}")
    stats = {"sim": statistics([r.log for r in recs], [r.sample_labels for r in recs])}
    if compare:
        if hapt_file().exists():
            from oil.motion.readers import read_hapt

            h = read_hapt(hapt_file())
            stats["hapt"] = statistics([r.log for r in h], [r.sample_labels for r in h])
        if ilc_site().exists():
            from oil.motion.readers import iter_ilc

            logs = [lg for _, lg in iter_ilc(ilc_site())]
            stats["ilc"] = statistics(
                logs, [np.full(len(lg.acc.t), "Walking,Straight,Flat", dtype=object) for lg in logs]
            )
    keys = ("step_hz", "walk_acc_std", "rest_acc_std", "rest_gyro_std_deg")
    click.echo(f"{'':6s}" + "".join(f"{k:>20s}" for k in keys))
    for name, s in stats.items():
        vals = "".join(f"{s[k]:20.3f}" if s[k] is not None else f"{'-':>20s}" for k in keys)
        click.echo(f"{name:6s}{vals}")
    write_json(json_out, stats)
