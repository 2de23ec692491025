"""Floor-plan parsing with ``oil.floorplan`` (any format) and the import report.

Parser errors become :class:`~server.errors.InvalidInput` naming the space and field;
:func:`server.services.ingest.import_floorplan` parses and stores in one transaction.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

from oil.floorplan.errors import FloorPlanError
from oil.floorplan.io import load_floorplan
from oil.floorplan.validation import ImportResult
from server.errors import InvalidInput
from server.services.buildings import ImportOutcome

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


def import_report(
    name: str, result: ImportResult, outcome: ImportOutcome, source_format: str | None
) -> dict[str, Any]:
    """The import report as a JSON-ready dict (the admin endpoint's answer)."""
    return {
        "building": name,
        "plan_version": outcome.building.plan_version,
        "format": source_format,
        "floors": outcome.floors,
        "spaces": outcome.spaces,
        "portals": outcome.portals,
        "report": [
            {
                "severity": str(i.severity),
                "code": str(i.code),
                "message": str(i.message),
                "space": i.space,
                "field": i.field,
            }
            for i in result.report
        ],
        "binds_linked": outcome.binds_linked,
        "binds_relinked": outcome.binds_relinked,
        "orphaned_binds": [{"id": u, "space": s} for u, s in outcome.orphaned_binds],
    }
