"""Reading buildings, floors and spaces (spaces as GeoJSON in local metres)."""

from __future__ import annotations

import hashlib
import json
from typing import Annotated

from fastapi import APIRouter, Query, Response
from fastapi.responses import JSONResponse

from server.api.deps import BuildingPath, CurrentUser, FloorPath, ReadSessionDep
from server.api.documents import GeoFeatureCollection
from server.api.responses import AUTH, ETAG_HEADERS, errors
from server.api.schemas import BuildingOut, BuildingSummary, FeatureCollection, FloorOut
from server.models import BuildingRow
from server.services import buildings as svc

router = APIRouter(prefix="/v1/buildings", tags=["buildings"])


class GeoJSONResponse(JSONResponse):
    media_type = "application/geo+json"


def plan_etag(building: BuildingRow, floor: str | None = None) -> str:
    """The export's ETag: a hash of the building's id, name and plan version, and of the
    floor for one floor's export (names may hold any character a header may not, such as
    ``"`` or non-Latin-1 text)."""
    key = f"{building.id}\x00{building.name}\x00{building.plan_version}".encode()
    if floor is not None:
        key += f"\x00{floor}".encode()
    return f'"plan-{hashlib.sha256(key).hexdigest()[:24]}"'


@router.get(
    "",
    response_model=list[BuildingSummary],
    summary="List the buildings",
    responses=errors(*AUTH),
)
def list_buildings(session: ReadSessionDep, _user: CurrentUser) -> list[BuildingSummary]:
    """Every building with its plan version and floor and space counts, by name."""
    return [
        BuildingSummary(
            name=b.name,
            plan_version=b.plan_version,
            floor_count=nf,
            space_count=ns,
            updated_at=b.updated_at,
        )
        for b, nf, ns in svc.list_buildings(session)
    ]


@router.get(
    "/{building}",
    response_model=BuildingOut,
    summary="Read a building",
    responses=errors(*AUTH, 404),
)
def read_building(
    building: BuildingPath, session: ReadSessionDep, _user: CurrentUser
) -> BuildingOut:
    """A building: plan version, source format, metadata and its floors."""
    b = svc.get_building(session, name=building)
    floors = [
        FloorOut(name=f.name, level=f.level, elevation=f.elevation, space_count=n)
        for f, n in svc.list_floors(session, building=b)
    ]
    return BuildingOut(
        name=b.name,
        plan_version=b.plan_version,
        floor_count=len(floors),
        space_count=sum(f.space_count for f in floors),
        updated_at=b.updated_at,
        source_format=b.source_format,
        metadata=b.metadata_json or {},
        floors=floors,
    )


@router.get(
    "/{building}/floors",
    response_model=list[FloorOut],
    summary="List a building's floors",
    responses=errors(*AUTH, 404),
)
def list_floors(
    building: BuildingPath, session: ReadSessionDep, _user: CurrentUser
) -> list[FloorOut]:
    """The building's floors by level: name, level, elevation (m) and space count."""
    b = svc.get_building(session, name=building)
    return [
        FloorOut(name=f.name, level=f.level, elevation=f.elevation, space_count=n)
        for f, n in svc.list_floors(session, building=b)
    ]


@router.get(
    "/{building}/floors/{floor}/spaces",
    response_model=FeatureCollection,
    response_class=GeoJSONResponse,
    summary="A floor's spaces as GeoJSON",
    responses=errors(*AUTH, 404),
)
def floor_spaces(
    building: BuildingPath, floor: FloorPath, session: ReadSessionDep, _user: CurrentUser
) -> FeatureCollection:
    """The floor's spaces as a GeoJSON FeatureCollection (polygons in local metres)."""
    b = svc.get_building(session, name=building)
    f = svc.get_floor(session, building=b, name=floor)
    features = [svc.space_feature(s, floor=f) for s in svc.list_spaces(session, floor=f)]
    return FeatureCollection.model_validate(
        {
            "features": features,
            "properties": {
                "building": b.name,
                "floor": f.name,
                "level": f.level,
                "elevation": f.elevation,
                "plan_version": b.plan_version,
                "units": "m",
            },
        }
    )


@router.get(
    "/{building}/floorplan",
    response_model=GeoFeatureCollection,
    response_class=GeoJSONResponse,
    summary="Export a building's floor plan",
    response_description="the plan as OIL GeoJSON (`ETag`: a hash of building and version)",
    responses={200: {"headers": {"ETag": ETAG_HEADERS["ETag"]}}, **errors(*AUTH, 404)},
)
def export_floorplan(
    building: BuildingPath,
    session: ReadSessionDep,
    _user: CurrentUser,
    floor: Annotated[
        str | None,
        Query(min_length=1, max_length=200, description="only this floor's spaces and portals"),
    ] = None,
) -> Response:
    """The stored plan as OIL's lossless GeoJSON (re-importable; local metres). With
    ``floor``: that floor's spaces and portals only (``oil:floors`` lists it alone; not a
    whole building to re-import)."""
    from oil.floorplan.geojson import dump_geojson

    plan = svc.load_building(session, name=building)
    b = svc.get_building(session, name=building)
    doc = dump_geojson(plan)
    if floor is not None:
        f = svc.get_floor(session, building=b, name=floor, field="query.floor")
        doc["features"] = [x for x in doc["features"] if x["properties"].get("floor") == f.name]
        doc["oil:floors"] = [x for x in doc["oil:floors"] if x["name"] == f.name]
    doc["oil:plan_version"] = b.plan_version
    return Response(
        json.dumps(doc).encode(),
        media_type="application/geo+json",
        headers={"ETag": plan_etag(b, floor)},
    )
