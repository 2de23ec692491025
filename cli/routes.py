"""``oil routes build``: the route network of a floor plan (thesis ch. 7), with a summary,
``--json``, the network as GeoJSON and one PNG per floor."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, cast

import click

from cli.options import json_option, png_option, write_json, write_output


def load_building(
    path: Path, *, units: str, rooms_layer: str | None = None, floor_separator: str | None = None
) -> Any:
    """A Building from a thesis XML / OIL GeoJSON / mall GeoJSON file, a DXF file or a mall
    site folder (one sub-folder per floor)."""
    from oil.floorplan.errors import FloorPlanError
    from oil.floorplan.mall import is_mall_site, load_mall_site

    try:
        if path.is_dir():
            if not is_mall_site(path):
                raise click.UsageError(
                    f"{path} is a folder but not a mall site (no */geojson_map.json)"
                )
            return load_mall_site(path)
        if path.suffix.lower() == ".dxf":
            from oil.floorplan.dxf import DxfLayerMap, load_dxf

            lm = DxfLayerMap(floor_separator=floor_separator)
            if rooms_layer is not None:
                lm = DxfLayerMap(rooms=(rooms_layer,), floor_separator=floor_separator)
            return load_dxf(path, layers=lm, units=None if units == "auto" else units)
        from oil.floorplan.io import load_floorplan

        return load_floorplan(
            path.read_bytes(),
            units="m" if units == "auto" else units,
            floor_name=path.parent.name if path.name == "geojson_map.json" else None,
        )
    except (FloorPlanError, ValueError, OSError) as exc:
        raise click.ClickException(f"cannot read {path}: {exc}") from None


def http_client(server: str, token: str | None) -> Any:
    """The httpx client for ``--building`` (a seam for tests)."""
    import httpx

    headers = {"Authorization": f"Bearer {token}"} if token else {}
    return httpx.Client(base_url=server.rstrip("/"), headers=headers, timeout=60.0)


def _get(client: Any, path: str) -> Any:
    import httpx

    try:
        r = client.get(path)
    except httpx.HTTPError as exc:
        raise click.ClickException(f"GET {path}: {exc}") from None
    try:
        doc = r.json()
    except ValueError:  # a captive portal's login page, a proxy's: not the OIL server
        doc = None
        if r.status_code == 200:
            kind = r.headers.get("content-type", "no content type")
            raise click.ClickException(
                f"GET {path}: 200 with a body that is not JSON ({kind}): "
                "a captive portal or a proxy, not the OIL server? (--server)"
            ) from None
    if r.status_code != 200:
        detail = r.text[:300]
        if isinstance(doc, dict):
            detail = doc.get("detail") or doc.get("title") or detail
        if 300 <= r.status_code < 400:
            detail = f"redirect to {r.headers.get('location', 'nowhere')}, not followed"
        raise click.ClickException(f"GET {path}: HTTP {r.status_code}: {detail}")
    return doc


def fetch_building(client: Any, name: str) -> tuple[Any, Any]:
    """A stored building's floors and spaces (``GET /v1/buildings/{b}``, ``.../floors/{f}/
    spaces``) and the route network the server built on import (``.../routes``). The API
    serves no portals, so the network is read, not rebuilt."""
    from urllib.parse import quote

    from shapely.geometry import Polygon, shape

    from oil.floorplan.model import Building, Floor, Space, SpaceCategory
    from oil.routes.network import RouteNetwork

    b = quote(name, safe="")
    info = _get(client, f"/v1/buildings/{b}")
    floors = []
    for f in sorted(info.get("floors", []), key=lambda f: f["level"]):
        doc = _get(client, f"/v1/buildings/{b}/floors/{quote(f['name'], safe='')}/spaces")
        spaces = []
        for feat in doc.get("features", []):
            p = feat["properties"]
            geom = feat.get("geometry") or {}
            poly = cast(Polygon, shape(geom)) if geom.get("type") == "Polygon" else None
            spaces.append(
                Space(
                    p["name"],
                    p.get("type_code", ""),
                    SpaceCategory(p["category"]),
                    tuple(p.get("centroid") or (0.0, 0.0)),
                    poly,
                )
            )
        floors.append(
            Floor(f["name"], int(f["level"]), float(f.get("elevation") or 0.0), tuple(spaces))
        )
    net = RouteNetwork.from_geojson(_get(client, f"/v1/buildings/{b}/routes"))
    return Building(info.get("name", name), tuple(floors)), net


def summary(net: Any, building: Any, build_s: float) -> dict[str, Any]:
    accessible = [s.name for f in building.floors for s in f.spaces if s.category.accessible]
    floors = []
    comps = net.components_per_floor()
    ft = net.metadata.get("floor_timings", {})
    for f in building.floors:
        m = net.floor == f.name
        e = m[net.edges[:, 0]] & m[net.edges[:, 1]] if net.n_edges else m[:0]
        floors.append(
            {
                "name": f.name,
                "level": f.level,
                "spaces": len(f.spaces),
                "nodes": int(m.sum()),
                "edges": int(e.sum()),
                "components": comps.get(f.name, 0),
                "build_s": round(ft.get(f.name, 0.0), 4),
            }
        )
    kinds = {k: int((net.edge_kind == k).sum()) for k in sorted(set(net.edge_kind.tolist()))}
    return {
        "building": building.name,
        "floors": floors,
        "nodes": net.n_nodes,
        "edges": net.n_edges,
        "edge_kinds": kinds,
        "doors": int(net.door.sum()),
        "components": comps,
        "unreachable_spaces": net.unreachable_spaces(accessible),
        "build_s": round(build_s, 4),
    }


def _units(value: str) -> str:
    """``--units``: auto, a unit name or a positive factor, checked before any file is read."""
    if value == "auto":
        return value
    from oil.floorplan.errors import FloorPlanError
    from oil.floorplan.units import metres_per_unit

    try:
        metres_per_unit(value)
    except FloorPlanError as exc:
        raise click.BadParameter(str(exc)) from None
    return value


@click.group("routes")
def routes() -> None:
    """Route networks from floor plans (thesis chapter 7)."""


@routes.command("build")
@click.argument("file", type=click.Path(exists=True, path_type=Path), required=False)
@click.option(
    "--building",
    "building_name",
    default=None,
    help="Read a stored building from the server instead of FILE: its floors and "
    "spaces and the route network the server built on import (the API serves "
    "no portals, so it is read, not rebuilt).",
)
@click.option(
    "--server",
    default="http://127.0.0.1:8000",
    show_default=True,
    envvar="OIL_SERVER",
    help="Server URL for --building.",
)
@click.option("--token", default=None, envvar="OIL_TOKEN", help="Bearer token for --building.")
@json_option(help="Write the summary as JSON here.")
@click.option(
    "--geojson",
    "geojson_out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write the network (nodes and edges) as GeoJSON here.",
)
@png_option(help="Draw one PNG per floor into this folder.")
@click.option(
    "--units",
    default="auto",
    show_default=True,
    callback=lambda _ctx, _param, value: _units(value),
    help="Units of a thesis XML or DXF file (m, ft, mm...); auto = metres for XML, "
    "$INSUNITS for DXF.",
)
@click.option("--rooms-layer", default=None, help="DXF: the rooms layer (default ROOMS).")
@click.option(
    "--floor-separator",
    default=None,
    help="DXF: layers are '<floor><sep><layer>' (e.g. '$' for L1$ROOMS).",
)
@click.option(
    "--thesis",
    is_flag=True,
    help="Thesis-only variant: no contour smoothing/densifying, no spur pruning, "
    "k-nearest portal links.",
)
def build(
    file: Path | None,
    building_name: str | None,
    server: str,
    token: str | None,
    json_out: Path | None,
    geojson_out: Path | None,
    png_dir: Path | None,
    units: str,
    rooms_layer: str | None,
    floor_separator: str | None,
    thesis: bool,
) -> None:
    """Build the route network of FILE: a thesis XML file, an OIL GeoJSON file, a DXF file,
    or a mall site folder such as ../shared/data/ilc/site1 — or read a stored building's
    network with --building."""
    from tqdm import tqdm

    from oil.routes.build import RouteParams, build_route_network

    if (file is None) == (building_name is None):
        raise click.UsageError("give either FILE or --building B")
    if building_name is not None:
        with http_client(server, token) as client:
            try:
                building, net = fetch_building(client, building_name)
            except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
                # JSON of another shape (another server, another version): one line
                raise click.ClickException(
                    f"{server} answered with a building the command cannot read: {exc!r}"
                ) from None
        build_s = float(net.metadata.get("build_s") or 0.0)
    else:
        assert file is not None  # one of FILE and --building, checked above
        res = load_building(
            file, units=units, rooms_layer=rooms_layer, floor_separator=floor_separator
        )
        building = res.building
        if not building.floors:
            raise click.ClickException(f"{file}: no floors")
        params = (
            RouteParams(densify=None, smooth=None, prune=False, link="nearest")
            if thesis
            else RouteParams()
        )
        t0 = time.perf_counter()
        with tqdm(total=len(building.floors), desc="floors", unit="floor", leave=False) as bar:
            net = build_route_network(building, params, progress=lambda _n: bar.update(1))
        build_s = time.perf_counter() - t0
    out = summary(net, building, build_s)
    click.echo(
        f"{building.name}: {out['nodes']} nodes, {out['edges']} edges "
        f"({', '.join(f'{k} {v}' for k, v in out['edge_kinds'].items())}), "
        f"built in {build_s:.2f} s"
    )
    for f in out["floors"]:
        click.echo(
            f"  {f['name']:>8}: {f['spaces']:5d} spaces {f['nodes']:6d} nodes "
            f"{f['edges']:6d} edges {f['components']:3d} component(s) "
            f"{f['build_s']:.3f} s"
        )
    if out["unreachable_spaces"]:
        click.echo(
            f"  unreachable spaces ({len(out['unreachable_spaces'])}): "
            + ", ".join(out["unreachable_spaces"][:20])
        )
    try:
        write_json(json_out, out)
        if geojson_out:
            write_output(geojson_out, json.dumps(net.to_geojson()))
        if png_dir:
            from oil.routes.plot import plot_floor

            png_dir.mkdir(parents=True, exist_ok=True)
            for f in tqdm(building.floors, desc="png", leave=False):
                safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in f.name)
                plot_floor(net, f, png_dir / f"routes_{safe}.png")
            click.echo(f"  PNGs in {png_dir}")
    except OSError as exc:
        raise click.ClickException(str(exc)) from None
