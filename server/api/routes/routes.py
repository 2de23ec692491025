"""``GET /v1/buildings/{b}/routes``: the building's route network as GeoJSON (thesis ch. 7).

Nodes are Points and edges LineStrings, with their properties
(:meth:`oil.routes.network.RouteNetwork.to_geojson`); the ETag is the plan version.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path, Query, Request
from fastapi.responses import JSONResponse

from server.api.deps import CurrentUser, SessionDep
from server.api.routes.fingerprints import CACHE_CONTROL, etag_matches, not_modified
from server.errors import NotFound
from server.problems import Problem
from server.services.buildings import get_building, get_floor
from server.services.routes import floor_subset, get_network

router = APIRouter(prefix="/v1/buildings", tags=["routes"])


@router.get(
    "/{building}/routes",
    responses={
        200: {"content": {"application/geo+json": {}}},
        304: {"description": "not modified"},
        409: {"description": "the plan could not be turned into a route network"},
    },
)
def get_routes(
    request: Request,
    building: Annotated[str, Path(min_length=1, max_length=200)],
    session: SessionDep,
    _user: CurrentUser,
    floor: Annotated[
        str | None,
        Query(
            min_length=1,
            max_length=200,
            description="only this floor's nodes and the edges touching it",
        ),
    ] = None,
) -> Any:
    """The route network built when the building's current plan was imported; with
    ``floor``, the nodes of that floor and the edges touching it (vertical edges keep
    ``floor``/``floor_to``; node ids are the network's)."""
    b = get_building(session, name=building)
    f = (
        get_floor(session, building=b, name=floor, field="query.floor")
        if floor is not None
        else None
    )
    row = get_network(session, building=b)
    if row is None or row.plan_version != b.plan_version:
        raise NotFound(f"no route network for plan version {b.plan_version} of {b.name!r}")
    if row.error:
        raise Problem(409, f"route network build failed: {row.error}", code="routes-failed")
    etag = f'"routes-{b.id}-{row.plan_version}-{f.id if f is not None else "all"}"'
    if etag_matches(request, etag):
        return not_modified(etag)
    doc = dict(row.geojson) if f is None else floor_subset(row.geojson, f.name)
    doc["properties"] = {
        **(doc.get("properties") or {}),
        "plan_version": row.plan_version,
        "summary": row.summary,
        "build_s": row.build_s,
    }
    return JSONResponse(
        doc,
        media_type="application/geo+json",
        headers={"ETag": etag, "Cache-Control": CACHE_CONTROL},
    )
