"""Who the token is (``GET /v1/me``), registering one's devices, and deleting one's own
positions (``DELETE /v1/me/positions``)."""

from __future__ import annotations

from fastapi import APIRouter, Response, status

from server.api.deps import CurrentUser, JsonBody, ReadSessionDep, SessionDep
from server.api.responses import problems
from server.api.web_schemas import DeletedOut, DeviceOut, DeviceRegisterIn, MeOut
from server.models import DeviceRow
from server.services import positions as svc

router = APIRouter(prefix="/v1/me", tags=["me"])


def device_out(d: DeviceRow) -> DeviceOut:
    return DeviceOut(
        id=d.id,
        client_id=d.client_id,
        model=d.model,
        positions_consent=bool(d.positions_consent),
        created_at=d.created_at,
    )


@router.get(
    "",
    response_model=MeOut,
    summary="Who the token is",
    description="The token's user (id, name, role `admin` or `user`) and their devices "
    "with each one's position-report consent.",
    responses=problems(401),
)
def read_me(session: ReadSessionDep, user: CurrentUser) -> MeOut:
    return MeOut(
        id=user.id,
        name=user.name,
        role="admin" if user.role == "admin" else "user",
        devices=[device_out(d) for d in svc.user_devices(session, user=user)],
    )


@router.post(
    "/devices",
    dependencies=[JsonBody],
    status_code=status.HTTP_201_CREATED,
    response_model=DeviceOut,
    summary="Register one of your devices",
    description="Idempotent on `client_id`: 201 when the device is new, 200 with the "
    "existing device otherwise (its model updated when given). Devices are also created "
    "by their first scan or bind upload.",
    responses={200: {"description": "the device existed already"}, **problems(401, 415, 422)},
)
def register_device(
    body: DeviceRegisterIn, session: SessionDep, user: CurrentUser, response: Response
) -> DeviceOut:
    try:
        dev, created = svc.register_device(
            session, user=user, client_id=body.client_id, model=body.model
        )
        out = device_out(dev)
        session.commit()
    except BaseException:
        session.rollback()
        raise
    if not created:
        response.status_code = status.HTTP_200_OK
    return out


@router.delete(
    "/positions",
    response_model=DeletedOut,
    summary="Delete all your positions",
    description="Every stored position of every device of the caller, deleted now.",
    responses=problems(401),
)
def delete_my_positions(session: SessionDep, user: CurrentUser) -> DeletedOut:
    try:
        ids = [d.id for d in svc.user_devices(session, user=user)]
        n = svc.delete_positions(session, device_ids=ids)
        session.commit()
    except BaseException:
        session.rollback()
        raise
    return DeletedOut(deleted=n)
