"""``oil admin reclassify``: re-run the erroneous-bind filter over a building.

Acts directly on the database (like ``oil admin create-token``): the configured filter
(``contrast`` unless ``OIL_FILTER_METHOD`` or ``--method`` says ``thesis``, Algorithm 2)
over every space of the building with binds, then its fingerprints and Voronoi coverage rebuilt, in
one transaction (the same as ``POST /v1/admin/buildings/{b}/reclassify``).
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from cli.options import write_output
from cli.serve import existing_database_or_fail, migrate_or_fail, settings_for

#: The server's default filter method (``OrganicSettings.method``; the server is imported
#: only when the command runs, and a test holds the two equal).
DEFAULT_METHOD = "contrast"


@click.command("reclassify")
@click.argument("building")
@click.option(
    "--database-url",
    default=None,
    help="SQLAlchemy URL (default: $OIL_DATABASE_URL, else sqlite:///./oil.db).",
)
@click.option(
    "--method",
    type=click.Choice(["thesis", "contrast"]),
    default=None,
    help=(
        "Filter method (default: $OIL_FILTER_METHOD, else "
        f"{DEFAULT_METHOD}; thesis = Algorithm 2 as written)."
    ),
)
@click.option(
    "--d-star",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Clustering cut-off d* in dB (default 12, §3.2.2).",
)
@click.option("--dry-run", is_flag=True, help="Report what would change; store nothing.")
@click.option(
    "--json",
    "json_out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also write the summary as JSON.",
)
def reclassify(
    building: str,
    database_url: str | None,
    method: str | None,
    d_star: float | None,
    dry_run: bool,
    json_out: Path | None,
) -> None:
    """Re-run the bind filter over BUILDING; print status counts and changes."""
    from dataclasses import replace

    from server.db import make_engine, make_sessionmaker
    from server.errors import NotFound
    from server.organic.pipeline import BindPipeline
    from server.services.buildings import get_building

    settings = settings_for(database_url)
    pipeline = BindPipeline.from_settings(settings.organic)
    config = pipeline.config
    if method is not None:
        config = replace(config, method=method)
    if d_star is not None:
        config = replace(config, d_star=d_star)
    existing_database_or_fail(settings.database_url, "to reclassify")
    migrate_or_fail(settings.database_url)
    engine = make_engine(settings.database_url)
    try:
        with make_sessionmaker(engine)() as session:
            try:
                b = get_building(session, name=building)
            except NotFound as exc:
                raise click.ClickException(f"unknown building {building!r}") from exc
            out = pipeline.reclassify(session, building=b, config=config)
            if dry_run:
                session.rollback()
            else:
                session.commit()
    finally:
        engine.dispose()
    out["dry_run"] = dry_run
    click.echo(
        f"{out['building']}: {out['spaces_examined']} spaces, {out['binds']} binds, "
        f"{out['changed']} status changes ({out['method']}); statuses "
        + ", ".join(f"{k} {v}" for k, v in out["statuses"].items())
        + f"; {out['fingerprints_changed']} fingerprints rebuilt"
        + (" (dry run: nothing stored)" if dry_run else "")
    )
    if json_out is not None:
        write_output(json_out, json.dumps(out, indent=2))
