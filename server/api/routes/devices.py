"""A device's position consent, its track and deleting its positions (personal data:
owners, and admins where said; another user's device is a 404)."""

from __future__ import annotations

from datetime import timedelta
from typing import Annotated, Any

from fastapi import APIRouter, Path, Query
from fastapi.responses import JSONResponse

from server.api.deps import CurrentUser, JsonBody, ReadSessionDep, SessionDep, SettingsDep
from server.api.responses import problems
from server.api.routes.me import device_out
from server.api.schemas import UTCTimestamp
from server.api.web_schemas import ConsentIn, DeletedOut, DeviceOut, TrackOut
from server.errors import InvalidInput
from server.models import utcnow
from server.services import positions as svc

router = APIRouter(prefix="/v1/devices", tags=["positions"])

DeviceId = Annotated[int, Path(ge=1, le=2**31 - 1, description="the server's device id")]


@router.put(
    "/{device_id}/positions-consent",
    dependencies=[JsonBody],
    response_model=DeviceOut,
    summary="Opt a device in to (or out of) position reports",
    description="Only the device's owner. `consent: false` stops storing its reports and "
    "deletes the ones stored.",
    responses=problems(401, 404, 415, 422),
)
def put_consent(
    device_id: DeviceId, body: ConsentIn, session: SessionDep, user: CurrentUser
) -> DeviceOut:
    try:
        dev = svc.get_device(session, device_id=device_id, user=user, admin_may=False)
        svc.set_consent(session, device=dev, consent=body.consent)
        session.flush()
        out = device_out(dev)
        session.commit()
    except BaseException:
        session.rollback()
        raise
    return out


@router.delete(
    "/{device_id}/positions",
    response_model=DeletedOut,
    summary="Delete a device's positions",
    description="Every stored position of the device (its owner, or an admin).",
    responses=problems(401, 404, 422),
)
def delete_device_positions(
    device_id: DeviceId, session: SessionDep, user: CurrentUser
) -> DeletedOut:
    try:
        dev = svc.get_device(session, device_id=device_id, user=user)
        n = svc.delete_positions(session, device_ids=[dev.id])
        session.commit()
    except BaseException:
        session.rollback()
        raise
    return DeletedOut(deleted=n)


@router.get(
    "/{device_id}/track",
    response_model=TrackOut,
    response_class=JSONResponse,
    summary="A device's track between two times",
    description="GeoJSON FeatureCollection (local metres): one LineString per run of "
    "positions on one floor (a Point for a run of one). When the interval holds positions "
    "from the on-device trajectory matcher (`source: matched`), the track is those only; "
    "else the WiFi ones. The device's owner, or an admin.",
    responses={
        200: {"content": {"application/geo+json": {}}},
        **problems(401, 404, 422),
    },
)
def get_track(
    device_id: DeviceId,
    session: ReadSessionDep,
    user: CurrentUser,
    settings: SettingsDep,
    start: Annotated[UTCTimestamp, Query(description="from (inclusive)")],
    end: Annotated[UTCTimestamp, Query(description="until (inclusive)")],
) -> Any:
    if end < start:
        raise InvalidInput("end is before start", field="query.end")
    dev = svc.get_device(session, device_id=device_id, user=user)
    since = utcnow() - timedelta(hours=settings.position_retention_hours)
    doc = svc.track(session, device=dev, start=start, end=end, since=since)
    return JSONResponse(doc, media_type="application/geo+json")
