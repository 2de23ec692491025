"""Admin endpoints: floor-plan import (``POST /v1/admin/buildings/{building}/floorplan``)."""

from __future__ import annotations

import email.message
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Path, Query, Request
from starlette.concurrency import run_in_threadpool

from oil.floorplan.limits import MAX_NAME_LENGTH, SEGMENT_PATTERN, name_problem
from server.api.deps import AdminUser, PipelineDep, SessionDep
from server.api.responses import ADMIN, errors
from server.api.web_schemas import DryRunImportOut
from server.errors import InvalidInput
from server.organic.pipeline import BindPipeline
from server.problems import Problem
from server.services.buildings import parse_overrides
from server.services.ingest import import_floorplan as import_floorplan_service
from server.services.plan_limits import PlanLimits

router = APIRouter(prefix="/v1/admin", tags=["admin"])

#: Accepted body media types → the format they suggest (``auto`` sniffs the content).
MEDIA_TYPES = {
    "application/xml": "thesis-xml",
    "text/xml": "thesis-xml",
    "application/geo+json": "geojson",
    "application/json": "geojson",
    "application/dxf": "dxf",
    "image/vnd.dxf": "dxf",
    "application/zip": "mall-zip",
}
_BODY_DOC: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "description": "the floor plan file: thesis XML, OIL GeoJSON, a mall "
        "geojson_map.json, a zip of a mall site or floor folder (geojson_map.json and "
        "floor_info.json per floor; server/services/mall_zip.py) or an ASCII DXF (layers: "
        "oil/floorplan/dxf.py)",
        "content": {
            "application/xml": {"schema": {"type": "string"}},
            "application/dxf": {"schema": {"type": "string"}},
            "application/zip": {"schema": {"type": "string", "format": "binary"}},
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
    if value in ("auto", "m", "ft", "mm", "cm", "in"):
        return value
    try:
        factor = float(value)
    except ValueError:
        raise InvalidInput(
            f"units must be auto, m, ft, mm, cm, in or a positive factor to metres, not {value!r}",
            field="query.units",
        ) from None
    if not (factor > 0 and factor < float("inf")):
        raise InvalidInput("units factor must be positive and finite", field="query.units")
    return factor


def _do_import(
    session: Any,
    pipeline: BindPipeline | None,
    data: bytes,
    *,
    name: str,
    fmt: str,
    units: str | float,
    overrides: dict[str, str],
    dry_run: bool,
    limits: PlanLimits,
) -> DryRunImportOut:
    return DryRunImportOut.model_validate(
        import_floorplan_service(
            session,
            pipeline=pipeline,
            name=name,
            data=data,
            format=fmt,
            units=units,
            type_overrides=overrides,
            dry_run=dry_run,
            limits=limits,
        )
    )


@router.post(
    "/buildings/{building}/floorplan",
    response_model=DryRunImportOut,
    openapi_extra=_BODY_DOC,
    summary="Import a floor plan (or check one: dry_run)",
    response_description="the import report",
    responses=errors(
        *ADMIN,
        413,
        415,
        s413="the body, or a zip member inflated (code zip-too-large, member named)",
        s415="not XML, GeoJSON, JSON, DXF or zip (field header.Content-Type)",
        s422="a plan that cannot be imported: `field` and `space` name the item",
    ),
)
async def import_floorplan(
    request: Request,
    building: Annotated[
        str,
        Path(
            min_length=1,
            max_length=MAX_NAME_LENGTH,
            pattern=SEGMENT_PATTERN,
            description="the building's name (created on its first import)",
            examples=["32"],
        ),
    ],
    session: SessionDep,
    pipeline: PipelineDep,
    _admin: AdminUser,
    format: Annotated[
        Literal["auto", "thesis-xml", "geojson", "mall", "dxf"], Query(description="file format")
    ] = "auto",
    units: Annotated[
        str,
        Query(
            max_length=32,
            description="'auto' (metres; DXF: its $INSUNITS header), 'm', 'ft', 'mm', 'cm', "
            "'in' or a factor to metres",
        ),
    ] = "auto",
    override: Annotated[
        list[str], Query(description="type→category override, e.g. 'LAB SP=room'")
    ] = [],  # noqa: B006 - FastAPI copies defaults
    dry_run: Annotated[
        bool, Query(description="true: report what the import would do, store nothing")
    ] = False,
) -> DryRunImportOut:
    """Import (or re-import) a building's floor plan; returns the repair report
    (``repaired``/``warning`` entries, and ``error`` entries for items that were dropped).

    A re-import replaces the plan in one transaction; binds follow their space by name,
    and binds whose space disappeared are kept and listed as orphaned. ``dry_run=true``
    parses and checks the file the same way and answers with the same report (the plan
    version it would get, the binds it would re-link or orphan), storing nothing.
    """
    problem = name_problem(building, "building")
    if problem:
        raise InvalidInput(problem, field="path.building", code="invalid-name")
    media_type = _media_type(request)
    data = await request.body()
    if not data.strip():
        raise InvalidInput("the request body is empty", field="body")
    factor = _units(units)
    overrides = parse_overrides(override)
    fmt = _format(format, media_type, data)
    limits = PlanLimits.from_settings(request.app.state.settings)
    report = await run_in_threadpool(
        _do_import,
        session,
        pipeline,
        data,
        name=building,
        fmt=fmt,
        units=factor,
        overrides=overrides,
        dry_run=dry_run,
        limits=limits,
    )
    if not dry_run:
        request.app.state.cell_builder.wake()  # a new plan: the floors' cells are stale
    return report


def _format(format: str, media_type: str, data: bytes) -> str:
    """The format to parse: the asked one, else what the media type says (XML), else
    sniffed among the JSON formats; a body that is not what its media type declares
    (XML sent as GeoJSON) is refused, not sniffed."""
    declared = MEDIA_TYPES[media_type]
    if declared == "mall-zip":
        if format not in ("auto", "mall"):
            raise InvalidInput(
                f"a zip body holds a mall plan, not format {format!r}", field="query.format"
            )
        return declared
    if format == "auto" and declared in ("thesis-xml", "dxf"):
        return declared
    if declared == "geojson" and format in ("auto", "geojson", "mall"):
        head = data.lstrip(b"\xef\xbb\xbf \t\r\n")[:1]
        if head != b"{":
            raise InvalidInput(
                f"the body is not a JSON object, but the Content-Type says {media_type}",
                field="body",
                code="invalid-json",
            )
    return format
