"""Admin endpoints: floor-plan import (``POST /v1/admin/buildings/{name}/floorplan``)."""

from __future__ import annotations

import email.message
import logging
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Path, Query, Request
from starlette.concurrency import run_in_threadpool

from server.api.deps import AdminUser, SessionDep
from server.api.schemas import ImportOut, IssueOut, OrphanOut
from server.problems import InvalidInput, Problem
from server.services.buildings import import_building, parse_overrides

router = APIRouter(prefix="/v1/admin", tags=["admin"])
log = logging.getLogger("oil.server")

#: Accepted body media types → the format they suggest (``auto`` sniffs the content).
MEDIA_TYPES = {
    "application/xml": "thesis-xml",
    "text/xml": "thesis-xml",
    "application/geo+json": "geojson",
    "application/json": "geojson",
}
_BODY_DOC: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "description": "the floor plan file: thesis XML, OIL GeoJSON or a mall geojson_map.json",
        "content": {
            "application/xml": {"schema": {"type": "string"}},
            "application/geo+json": {"schema": {"type": "object"}},
            "application/json": {"schema": {"type": "object"}},
        },
    }
}


def _media_type(request: Request) -> str:
    raw = request.headers.get("content-type")
    if not raw:
        raise Problem(415, "a Content-Type is required", field="header.Content-Type")
    msg = email.message.Message()
    msg["content-type"] = raw
    mt = msg.get_content_type()
    if mt not in MEDIA_TYPES:
        raise Problem(
            415,
            f"unsupported media type {mt!r}; use one of {', '.join(MEDIA_TYPES)}",
            field="header.Content-Type",
        )
    return mt


def _units(value: str) -> str | float:
    if value in ("m", "ft"):
        return value
    try:
        factor = float(value)
    except ValueError:
        raise InvalidInput(
            f"units must be 'm', 'ft' or a positive factor to metres, not {value!r}",
            field="query.units",
        ) from None
    if not (factor > 0 and factor < float("inf")):
        raise InvalidInput("units factor must be positive and finite", field="query.units")
    return factor


def _parse(data: bytes, *, fmt: str, units: str | float, name: str, overrides: dict[str, str]):
    from oil.floorplan.errors import FloorPlanError
    from oil.floorplan.io import load_floorplan

    try:
        return load_floorplan(
            data, format=fmt, units=units, building_name=name, type_overrides=overrides or None
        )
    except FloorPlanError as exc:
        field = getattr(exc, "field", None)
        space = getattr(exc, "space", None)
        code = getattr(exc, "code", None) or "invalid-floorplan"
        where = field or ("space" if space else "body")
        detail = str(exc) if not space or space in str(exc) else f"space {space!r}: {exc}"
        raise InvalidInput(
            detail,
            field=f"body.{where}" if not where.startswith("body") else where,
            code=code,
            errors=[{"field": where, "space": space, "message": str(exc), "code": code}],
        ) from exc
    except Exception as exc:  # the parsers must never turn bad input into a 500
        log.warning("floor-plan parser failed: %r", exc)
        raise InvalidInput(
            f"could not parse the floor plan: {exc}", field="body", code="unparseable"
        ) from exc


def _do_import(
    session: Any,
    data: bytes,
    *,
    name: str,
    fmt: str,
    units: str | float,
    overrides: dict[str, str],
) -> ImportOut:
    result = _parse(data, fmt=fmt, units=units, name=name, overrides=overrides)
    report = [
        IssueOut(
            severity=str(i.severity),
            code=str(i.code),
            message=str(i.message),
            space=i.space,
            field=i.field,
        )
        for i in result.report
    ]
    source_format = result.building.metadata.get("source_format", fmt if fmt != "auto" else None)
    outcome = import_building(
        session, name=name, building=result.building, source_format=source_format
    )
    return ImportOut(
        building=name,
        plan_version=outcome.building.plan_version,
        format=source_format,
        floors=outcome.floors,
        spaces=outcome.spaces,
        portals=outcome.portals,
        report=report,
        binds_linked=outcome.binds_linked,
        binds_relinked=outcome.binds_relinked,
        orphaned_binds=[OrphanOut(id=u, space=s) for u, s in outcome.orphaned_binds],
    )


@router.post(
    "/buildings/{name}/floorplan",
    response_model=ImportOut,
    openapi_extra=_BODY_DOC,
    responses={415: {"description": "unsupported media type"}},
)
async def import_floorplan(
    request: Request,
    name: Annotated[str, Path(min_length=1, max_length=200, pattern=r"^[^\x00-\x1f/]+$")],
    session: SessionDep,
    _admin: AdminUser,
    format: Annotated[
        Literal["auto", "thesis-xml", "geojson", "mall"], Query(description="file format")
    ] = "auto",
    units: Annotated[
        str, Query(max_length=32, description="'m', 'ft' or a factor to metres")
    ] = "m",
    override: Annotated[
        list[str], Query(description="type→category override, e.g. 'LAB SP=room'")
    ] = [],  # noqa: B006 - FastAPI copies defaults
) -> ImportOut:
    """Import (or re-import) a building's floor plan; returns the repair report
    (``repaired``/``warning`` entries, and ``error`` entries for items that were dropped).

    A re-import replaces the plan in one transaction; binds follow their space by name,
    and binds whose space disappeared are kept and listed as orphaned.
    """
    media_type = _media_type(request)
    data = await request.body()
    if not data.strip():
        raise InvalidInput("the request body is empty", field="body")
    factor = _units(units)
    overrides = parse_overrides(override)
    fmt = format
    if fmt == "auto" and MEDIA_TYPES[media_type] == "thesis-xml":
        fmt = "thesis-xml"
    return await run_in_threadpool(
        _do_import, session, data, name=name, fmt=fmt, units=factor, overrides=overrides
    )
