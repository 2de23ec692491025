"""Floor-plan parsing with ``oil.floorplan`` (any format) and the import report.

Parser errors become :class:`~server.errors.InvalidInput` naming the space and field;
:func:`server.services.ingest.import_floorplan` parses and stores in one transaction.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from oil.floorplan.errors import FloorPlanError
from oil.floorplan.io import load_floorplan
from oil.floorplan.validation import ImportResult
from server.errors import InvalidInput
from server.models import BindRow, BuildingRow
from server.services.buildings import ImportOutcome

if TYPE_CHECKING:
    from server.services.plan_limits import PlanLimits

log = logging.getLogger("oil.server")


def parse_floorplan(
    data: bytes,
    *,
    format: str = "auto",
    units: str | float = "m",
    building_name: str | None = None,
    type_overrides: Mapping[str, str] | None = None,
) -> ImportResult:
    """Parse, validate and repair (422 :class:`InvalidInput` on unrecoverable input)."""
    try:
        return load_floorplan(
            data,
            format=format,
            units=units,
            building_name=building_name,
            type_overrides=type_overrides or None,
        )
    except FloorPlanError as exc:
        raise floorplan_problem(exc) from exc
    except Exception as exc:  # the parsers must never turn bad input into a 500
        log.warning("floor-plan parser failed: %r", exc)
        raise InvalidInput(
            f"could not parse the floor plan: {exc}", field="body", code="unparseable"
        ) from exc


def parse_mall_zip(data: bytes, *, building_name: str, limits: PlanLimits) -> ImportResult:
    """A zipped mall site or floor folder (:mod:`server.services.mall_zip`): members read
    within bounds, each floor's GeoJSON checked as a plain mall body is, then parsed."""
    from server.services import mall_zip, plan_limits

    floors = mall_zip.read_mall_zip(
        data, limits=mall_zip.ZipLimits.for_member_bytes(limits.zip_member_bytes)
    )
    for floor, files in floors.items():
        try:
            plan_limits.check_document(files["geojson_map.json"], "mall", limits)
        except InvalidInput as exc:
            exc.extra.setdefault("member", f"{floor}/geojson_map.json")
            raise
    try:
        return mall_zip.load_mall_zip(floors, building_name=building_name)
    except FloorPlanError as exc:
        raise floorplan_problem(exc) from exc
    except Exception as exc:  # the parsers must never turn bad input into a 500
        log.warning("mall zip parser failed: %r", exc)
        raise InvalidInput(
            f"could not parse the zipped mall plan: {exc}", field="body", code="unparseable"
        ) from exc


def floorplan_problem(exc: FloorPlanError) -> InvalidInput:
    field = exc.field or ("space" if exc.space else None)
    path = (
        "body" if not field else (field if field.startswith(("body", "query")) else f"body.{field}")
    )
    if field in ("format", "units"):
        path = f"query.{field}"
    detail = str(exc)
    if exc.space and exc.space not in detail:
        detail = f"space {exc.space!r}: {detail}"
    return InvalidInput(
        detail,
        field=path,
        code=exc.code or "invalid-floorplan",
        errors=[{"field": path, "space": exc.space, "message": str(exc), "code": exc.code}],
        extra={"space": exc.space} if exc.space else None,
    )


def source_format(result: ImportResult, format: str | None) -> str | None:
    """The plan's source format: as the parser recorded it, else as asked."""
    meta = result.building.metadata
    return (
        meta.get("source_format")
        or meta.get("format")
        or (format if format and format != "auto" else None)
    )


def _issues(result: ImportResult) -> list[dict[str, Any]]:
    return [
        {
            "severity": str(i.severity),
            "code": str(i.code),
            "message": str(i.message),
            "space": i.space,
            "field": i.field,
        }
        for i in result.report
    ]


def dry_run_report(
    session: Session, *, name: str, result: ImportResult, source_format: str | None
) -> dict[str, Any]:
    """What importing ``result`` as building ``name`` would do, read-only: the repair
    report, the counts, and the binds it would re-link or orphan (binds follow their space
    by name, as :func:`server.services.buildings.store_plan` does)."""
    plan = result.building
    names = {sp.name for fl in plan.floors for sp in fl.spaces}
    b = session.scalar(select(BuildingRow).where(BuildingRow.name == name))
    binds = (
        session.execute(
            select(BindRow.client_uuid, BindRow.space_name, BindRow.space_id)
            .where(BindRow.building_id == b.id)
            .order_by(BindRow.id)
        ).all()
        if b is not None
        else []
    )
    return {
        "building": name,
        "dry_run": True,
        "plan_version": (b.plan_version + 1) if b is not None else 1,
        "format": source_format,
        "floors": len(plan.floors),
        "spaces": len(names),
        "portals": sum(len(fl.portals) for fl in plan.floors),
        "report": _issues(result),
        "binds_linked": sum(1 for _, s, _ in binds if s in names),
        "binds_relinked": sum(1 for _, s, sid in binds if sid is None and s in names),
        "orphaned_binds": [{"id": str(u), "space": s} for u, s, _ in binds if s not in names],
    }


def import_report(
    name: str, result: ImportResult, outcome: ImportOutcome, source_format: str | None
) -> dict[str, Any]:
    """The import report as a JSON-ready dict (the admin endpoint's answer)."""
    return {
        "dry_run": False,
        "building": name,
        "plan_version": outcome.building.plan_version,
        "format": source_format,
        "floors": outcome.floors,
        "spaces": outcome.spaces,
        "portals": outcome.portals,
        "report": _issues(result),
        "binds_linked": outcome.binds_linked,
        "binds_relinked": outcome.binds_relinked,
        "orphaned_binds": [{"id": u, "space": s} for u, s in outcome.orphaned_binds],
    }
