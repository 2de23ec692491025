"""Admin endpoints: floor-plan import (``POST /v1/admin/buildings/{name}/floorplan``)."""

from __future__ import annotations

import email.message
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Path, Query, Request
from starlette.concurrency import run_in_threadpool

from server.api.deps import AdminUser, PipelineDep, SessionDep
from server.api.responses import problems
from server.api.web_schemas import DryRunImportOut
from server.errors import InvalidInput
from server.organic.pipeline import BindPipeline
from server.problems import Problem
from server.services.buildings import parse_overrides
from server.services.ingest import import_floorplan as import_floorplan_service

router = APIRouter(prefix="/v1/admin", tags=["admin"])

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
        )
    )


@router.post(
    "/buildings/{name}/floorplan",
    response_model=DryRunImportOut,
    openapi_extra=_BODY_DOC,
    summary="Import a floor plan (or check one: dry_run)",
    responses=problems(401, 403, 415, 422),
)
async def import_floorplan(
    request: Request,
    name: Annotated[str, Path(min_length=1, max_length=200, pattern=r"^[^\x00-\x1f/]+$")],
    session: SessionDep,
    pipeline: PipelineDep,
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
        _do_import,
        session,
        pipeline,
        data,
        name=name,
        fmt=fmt,
        units=factor,
        overrides=overrides,
        dry_run=dry_run,
    )
