"""``oil sim building``: write the deterministic sample office building as thesis XML and/or
OIL GeoJSON, and print a summary."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import click


def summarize(building) -> dict:  # type: ignore[no-untyped-def]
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
    try:
        path.write_bytes(data)
    except OSError as exc:
        raise click.ClickException(f"cannot write {path}: {exc}") from None


#: Figure 7-6's colours by category.
CATEGORY_COLOURS = {
    "room": "#7fc97f",
    "common": "#fdd866",
    "corridor": "#bdbdbd",
    "vertical": "#6baed6",
    "inaccessible": "#525252",
    "other": "#f0f0f0",
}


def plot_building(building, path: Path) -> None:  # type: ignore[no-untyped-def]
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
    fig.savefig(path, dpi=150)
    plt.close(fig)


@click.command("building")
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed.")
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
@click.option(
    "--json",
    "json_out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also write the summary as JSON here.",
)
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
    if json_out is not None:
        _write(json_out, json.dumps(summary, indent=2).encode())
        click.echo(f"wrote {json_out}")
    if png_out is not None:
        try:
            plot_building(b, png_out)
        except OSError as exc:
            raise click.ClickException(f"cannot write {png_out}: {exc}") from None
        click.echo(f"wrote {png_out}")
