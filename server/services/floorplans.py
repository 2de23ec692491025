"""Floor-plan import: parse with ``oil.floorplan`` (any format), then store.

Used by the admin endpoint and by ``oil import-floorplan --database-url``. Parser errors
become 422 problems naming the space and field; nothing is written unless the whole plan
is stored (:func:`server.services.buildings.import_building` is one transaction).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

from sqlalchemy.orm import Session

from oil.floorplan.errors import FloorPlanError
from oil.floorplan.io import detect_format, load_floorplan
from oil.floorplan.validation import ImportResult
from server.problems import InvalidInput
from server.services.buildings import import_building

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


def store_floorplan(
    session: Session, *, name: str, result: ImportResult, format: str | None
) -> dict[str, Any]:
    """Store a parsed plan as building ``name``; the import report as a JSON-ready dict."""
    meta = result.building.metadata
    source_format = (
        meta.get("source_format")
        or meta.get("format")
        or (format if format and format != "auto" else None)
    )
    outcome = import_building(
        session, name=name, building=result.building, source_format=source_format
    )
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


def import_floorplan(
    session: Session,
    *,
    name: str,
    data: bytes,
    format: str = "auto",
    units: str | float = "m",
    type_overrides: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """Parse ``data`` and store it as building ``name`` (see :func:`store_floorplan`)."""
    result = parse_floorplan(
        data, format=format, units=units, building_name=name, type_overrides=type_overrides
    )
    if format == "auto":
        format = detect_format(data)  # parsed already, so it is one of the formats
    return store_floorplan(session, name=name, result=result, format=format)
