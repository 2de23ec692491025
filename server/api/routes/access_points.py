"""A floor's access points for the map's BSSID picker, and the spaces holding one BSSID
with its mean dBm and detection rate (read off the stored fingerprints)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path

from server.api.deps import CurrentUser, ReadSessionDep
from server.api.responses import problems
from server.api.web_schemas import (
    AccessPointOut,
    AccessPointSpacesOut,
    FloorAccessPointsOut,
    SpaceSignalOut,
)
from server.services import access_points as svc
from server.services.buildings import get_building, get_floor
from server.services.fingerprints import scope_version

router = APIRouter(prefix="/v1/buildings", tags=["fingerprints"])

BuildingName = Annotated[str, Path(min_length=1, max_length=200)]
FloorName = Annotated[str, Path(min_length=1, max_length=200)]
BssidPath = Annotated[
    str, Path(pattern=r"^[0-9A-Fa-f]{2}(:[0-9A-Fa-f]{2}){5}$", description="aa:bb:cc:dd:ee:ff")
]


@router.get(
    "/{building}/floors/{floor}/access-points",
    response_model=FloorAccessPointsOut,
    summary="The access points of a floor",
    description="Every BSSID in the floor's fingerprints: how many spaces hold it and its "
    "mean dBm over all their detections; most widespread first.",
    responses=problems(401, 404, 422),
)
def floor_access_points(
    building: BuildingName, floor: FloorName, session: ReadSessionDep, _user: CurrentUser
) -> FloorAccessPointsOut:
    b = get_building(session, name=building)
    f = get_floor(session, building=b, name=floor)
    return FloorAccessPointsOut(
        building=b.name,
        floor=f.name,
        fingerprint_version=scope_version(session, building=b, floor=f),
        access_points=[
            AccessPointOut.model_validate(a) for a in svc.floor_access_points(session, floor=f)
        ],
    )


@router.get(
    "/{building}/floors/{floor}/access-points/{bssid}",
    response_model=AccessPointSpacesOut,
    summary="One access point across a floor's spaces",
    description="Exactly the spaces whose fingerprints hold the BSSID: mean dBm, "
    "detections, scans and detection rate (detections / scans). An unheard BSSID: no "
    "spaces.",
    responses=problems(401, 404, 422),
)
def access_point_spaces(
    building: BuildingName,
    floor: FloorName,
    bssid: BssidPath,
    session: ReadSessionDep,
    _user: CurrentUser,
) -> AccessPointSpacesOut:
    b = get_building(session, name=building)
    f = get_floor(session, building=b, name=floor)
    ap = bssid.lower()
    return AccessPointSpacesOut(
        building=b.name,
        floor=f.name,
        bssid=ap,
        fingerprint_version=scope_version(session, building=b, floor=f),
        spaces=[
            SpaceSignalOut.model_validate(s)
            for s in svc.access_point_spaces(session, floor=f, bssid=ap)
        ],
    )
