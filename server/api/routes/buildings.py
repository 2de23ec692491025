"""Reading buildings, floors and spaces (spaces as GeoJSON in local metres)."""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import APIRouter, Path, Query, Response
from fastapi.responses import JSONResponse

from server.api.deps import CurrentUser, ReadSessionDep
from server.api.schemas import BuildingOut, BuildingSummary, FeatureCollection, FloorOut
from server.services import buildings as svc

router = APIRouter(prefix="/v1/buildings", tags=["buildings"])


class GeoJSONResponse(JSONResponse):
    media_type = "application/geo+json"


BuildingName = Annotated[str, Path(min_length=1, max_length=200)]
FloorName = Annotated[str, Path(min_length=1, max_length=200)]


@router.get("", response_model=list[BuildingSummary])
def list_buildings(session: ReadSessionDep, _user: CurrentUser) -> list[BuildingSummary]:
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


@router.get("/{building}", response_model=BuildingOut)
def read_building(
    building: BuildingName, session: ReadSessionDep, _user: CurrentUser
) -> BuildingOut:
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


@router.get("/{building}/floors", response_model=list[FloorOut])
def list_floors(
    building: BuildingName, session: ReadSessionDep, _user: CurrentUser
) -> list[FloorOut]:
    b = svc.get_building(session, name=building)
    return [
        FloorOut(name=f.name, level=f.level, elevation=f.elevation, space_count=n)
        for f, n in svc.list_floors(session, building=b)
    ]


@router.get(
    "/{building}/floors/{floor}/spaces",
    response_model=FeatureCollection,
    response_class=GeoJSONResponse,
)
def floor_spaces(
    building: BuildingName, floor: FloorName, session: ReadSessionDep, _user: CurrentUser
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
    responses={200: {"content": {"application/geo+json": {}}}},
)
def export_floorplan(
    building: BuildingName,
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
    tag = b.plan_version if floor is None else f"{b.plan_version}:{floor}"
    return Response(
        json.dumps(doc).encode(),
        media_type="application/geo+json",
        headers={"ETag": f'"{b.name}:{tag}"'},
    )
