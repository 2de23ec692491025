"""``oil import-floorplan``: import a floor plan into a server or straight into a database."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click

from cli.options import write_output
from cli.serve import migrate_or_fail, settings_for

_CONTENT_TYPES = {
    "thesis-xml": "application/xml",
    "geojson": "application/geo+json",
    "mall": "application/geo+json",
    "dxf": "application/dxf",
}
_UNIT_NAMES = ("auto", "m", "ft", "mm", "cm", "in")  # as the server's import endpoint


def format_report(out: dict[str, Any]) -> str:
    """A human-readable import report."""
    lines = [
        (
            f"building {out['building']!r}: plan version {out['plan_version']} "
            f"({out.get('format') or 'auto'}) — {out['floors']} floors, {out['spaces']} spaces, "
            f"{out['portals']} portals"
        ),
        (
            f"binds: {out['binds_linked']} linked, {out['binds_relinked']} re-linked, "
            f"{len(out['orphaned_binds'])} orphaned"
        ),
    ]
    for o in out["orphaned_binds"]:
        lines.append(f"  orphaned bind {o['id']} (space {o['space']!r} is gone)")
    counts: dict[str, int] = {}
    for i in out["report"]:
        counts[i["severity"]] = counts.get(i["severity"], 0) + 1
    lines.append("report: " + (", ".join(f"{n} {s}" for s, n in sorted(counts.items())) or "clean"))
    for i in out["report"]:
        where = f" [{i['space']}]" if i.get("space") else ""
        lines.append(f"  {i['severity']:8s} {i['code']}{where}: {i['message']}")
    return "\n".join(lines)


def _parse_overrides(items: tuple[str, ...]) -> dict[str, str]:
    out = {}
    for item in items:
        code, sep, cat = item.partition("=")
        if not sep:
            raise click.BadParameter(f"{item!r} is not TYPE=category", param_hint="--override")
        out[code.strip()] = cat.strip()
    return out


def _units(value: str) -> str | float:
    if value in _UNIT_NAMES:
        return value
    try:
        factor = float(value)
    except ValueError:
        factor = float("nan")
    if not 0 < factor < float("inf"):
        raise click.BadParameter(
            "use auto, m, ft, mm, cm, in or a positive factor to metres", param_hint="--units"
        )
    return factor


def _building_name(value: str) -> str:
    """``--building``: a name the API takes as a path segment (oil/floorplan/limits.py),
    checked before any file is read, the same for --server and --database-url."""
    from oil.floorplan.limits import name_problem

    problem = name_problem(value, "building")
    if problem:
        raise click.BadParameter(problem)
    return value


@click.command("import-floorplan")
@click.argument("path", type=click.Path(exists=True, path_type=Path))
@click.option(
    "--building",
    required=True,
    callback=lambda _ctx, _param, value: _building_name(value),
    help="Name to store the building under.",
)
@click.option(
    "--format",
    "fmt",
    default="auto",
    show_default=True,
    type=click.Choice(["auto", "thesis-xml", "geojson", "mall", "dxf"]),
)
@click.option(
    "--units",
    default="auto",
    show_default=True,
    help="Units of the file: auto (metres; a DXF file by its $INSUNITS header), m, ft (the "
    "thesis corpus), mm, cm, in, or a factor to metres.",
)
@click.option(
    "--override",
    multiple=True,
    metavar="TYPE=CATEGORY",
    help="Per-import Table 7.1 override, e.g. 'LAB SP=room' (repeatable).",
)
@click.option("--server", default=None, help="Import through this server's admin endpoint.")
@click.option("--token", default=None, envvar="OIL_TOKEN", help="Admin token (with --server).")
@click.option(
    "--database-url",
    default=None,
    help="Import straight into this database (default: $OIL_DATABASE_URL).",
)
@click.option(
    "--json",
    "json_out",
    type=click.Path(path_type=Path),
    default=None,
    help="Also write the report as JSON to this file.",
)
def import_floorplan(
    path: Path,
    building: str,
    fmt: str,
    units: str,
    override: tuple[str, ...],
    server: str | None,
    token: str | None,
    database_url: str | None,
    json_out: Path | None,
) -> None:
    """Import PATH (a file, or a mall site folder) as building NAME; print the report.

    A folder is read as an ILC mall site (one sub-folder per floor).
    """
    if server and database_url:
        raise click.UsageError("give either --server (with --token) or --database-url")
    overrides = _parse_overrides(override)
    scale = _units(units)
    local_report: list[dict[str, Any]] = []
    if path.is_dir():
        from oil.floorplan.mall import load_mall_site

        try:
            result = load_mall_site(path)
        except ValueError as exc:
            raise click.ClickException(str(exc)) from exc
        local_report = [i.as_dict() for i in result.report]
        fmt_sent = "mall"
    else:
        result = None
        fmt_sent = fmt
    if server:
        out = _via_server(
            path,
            result,
            server=server,
            token=token,
            building=building,
            fmt=fmt_sent,
            units=scale,
            overrides=overrides,
        )
    else:
        out = _via_database(
            path,
            result,
            database_url=database_url,
            building=building,
            fmt=fmt_sent,
            units=scale,
            overrides=overrides,
        )
    out["report"] = local_report + [i for i in out["report"] if i not in local_report]
    click.echo(format_report(out))
    if json_out:
        # the import is stored: say so, in one line
        error = "imported, but cannot write the report to {path}"
        write_output(json_out, json.dumps(out, indent=2), error=error)


def _via_server(path, result, *, server, token, building, fmt, units, overrides):
    from client import APIError, OilClient, OilError

    if not token:
        raise click.UsageError("--server needs --token (or $OIL_TOKEN)")
    try:
        client = OilClient(base_url=server, token=token)
    except ValueError as exc:
        raise click.UsageError(f"{exc} (--server, --token)") from None
    with client as oil:
        try:
            if result is not None:  # a mall site parsed here: send OIL's lossless GeoJSON
                from oil.floorplan.geojson import dump_geojson

                report = oil.import_floorplan(
                    building, dump_geojson(result.building), format="geojson", overrides=overrides
                )
            else:
                data = path.read_bytes()
                ctype = _CONTENT_TYPES.get(fmt)  # auto: the SDK tells by the bytes
                report = oil.import_floorplan(
                    building, data, format=fmt, units=units, overrides=overrides, content_type=ctype
                )
        except APIError as exc:
            raise click.ClickException(
                f"server refused the import: {exc.status} {exc.detail}"
                + (f" (field {exc.field})" if exc.field else "")
            ) from exc
        except OilError as exc:
            raise click.ClickException(f"cannot reach {server}: {exc}") from exc
    return {
        "building": report.building,
        "plan_version": report.plan_version,
        "format": report.format,
        "floors": report.floors,
        "spaces": report.spaces,
        "portals": report.portals,
        "report": [
            {
                "severity": i.severity,
                "code": i.code,
                "message": i.message,
                "space": i.space,
                "field": i.field,
            }
            for i in report.issues
        ],
        "binds_linked": report.binds_linked,
        "binds_relinked": report.binds_relinked,
        "orphaned_binds": [{"id": u, "space": s} for u, s in report.orphaned_binds],
    }


def _via_database(path, result, *, database_url, building, fmt, units, overrides):
    from dataclasses import replace

    from server.db import make_engine, make_sessionmaker
    from server.errors import DomainError
    from server.organic.pipeline import BindPipeline
    from server.services.buildings import parse_overrides
    from server.services.ingest import import_floorplan as import_service
    from server.services.ingest import store_floorplan

    settings = settings_for(database_url)
    pipeline = BindPipeline.from_settings(settings.organic) if settings.derived_state else None
    migrate_or_fail(settings.database_url)
    engine = make_engine(settings.database_url)
    try:
        with make_sessionmaker(engine)() as session:
            parse_overrides([f"{k}={v}" for k, v in overrides.items()])  # validates
            if result is not None:
                if overrides:
                    from oil.floorplan.io import apply_type_overrides

                    result = replace(
                        result, building=apply_type_overrides(result.building, overrides)
                    )
                return store_floorplan(
                    session, pipeline=pipeline, name=building, result=result, format="mall"
                )
            return import_service(
                session,
                pipeline=pipeline,
                name=building,
                data=path.read_bytes(),
                format=fmt,
                units=units,
                type_overrides=overrides,
            )
    except DomainError as exc:
        raise click.ClickException(
            f"import refused: {exc.detail}" + (f" (field {exc.field})" if exc.field else "")
        ) from exc
    finally:
        engine.dispose()
