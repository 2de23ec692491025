"""Bind review for administrators: ``GET /v1/admin/binds`` (filters, keyset pages),
``PATCH /v1/admin/binds/{id}`` (a manual override the filter never undoes), and the
per-space counts ``GET /v1/buildings/{b}/floors/{f}/bind-stats``."""

from __future__ import annotations

import uuid
from typing import Annotated

from fastapi import APIRouter, Path, Query

from server.api.deps import (
    AdminUser,
    CurrentUser,
    JsonBody,
    PipelineDep,
    ReadSessionDep,
    SessionDep,
)
from server.api.responses import problems
from server.api.schemas import UTCTimestamp
from server.api.web_schemas import (
    AdminBindOut,
    AdminBindPage,
    BindStatsOut,
    OverrideIn,
    OverrideOut,
    SpaceBindStats,
    Status,
)
from server.errors import Conflict
from server.services import bind_review as svc
from server.services.buildings import get_building, get_floor
from server.services.ingest import override_bind

router = APIRouter(tags=["bind review"])

NameQ = Query(min_length=1, max_length=200)


@router.get(
    "/v1/admin/binds",
    response_model=AdminBindPage,
    summary="Binds for review",
    description="Binds filtered by building, floor, space, status, orphaned and start "
    "time (`since <= start < until`), newest first; `next_cursor` fetches the next page "
    "(keyset: no bind is repeated or skipped while binds arrive). Admins only.",
    responses=problems(401, 403, 404, 422),
)
def list_binds(
    session: ReadSessionDep,
    _admin: AdminUser,
    building: Annotated[str | None, NameQ] = None,
    floor: Annotated[str | None, NameQ] = None,
    space: Annotated[str | None, NameQ] = None,
    status: Annotated[Status | None, Query()] = None,
    orphaned: Annotated[bool | None, Query()] = None,
    since: Annotated[UTCTimestamp | None, Query()] = None,
    until: Annotated[UTCTimestamp | None, Query()] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 100,
    cursor: Annotated[str | None, Query(min_length=1, max_length=64)] = None,
) -> AdminBindPage:
    query = svc.BindQuery(
        building=building,
        floor=floor,
        space=space,
        status=status,
        orphaned=orphaned,
        since=since,
        until=until,
    )
    rows, nxt = svc.list_binds(session, query=query, limit=limit, cursor=cursor)
    return AdminBindPage(
        items=[AdminBindOut.model_validate(r) for r in rows], next_cursor=nxt, limit=limit
    )


@router.patch(
    "/v1/admin/binds/{bind_id}",
    dependencies=[JsonBody],
    response_model=OverrideOut,
    summary="Override a bind's status",
    description="`accept`/`reject`: a manual status that the automatic filter (new "
    "binds, reclassify) never changes; `auto`: back to the filter, which decides it now. "
    "The space's fingerprint and its floor's coverage are rebuilt in the same "
    "transaction. Admins only; 409 when the server runs without derived state.",
    responses=problems(401, 403, 404, 409, 415, 422),
)
def patch_bind(
    bind_id: Annotated[uuid.UUID, Path(description="the bind's client UUID")],
    body: OverrideIn,
    session: SessionDep,
    pipeline: PipelineDep,
    _admin: AdminUser,
) -> OverrideOut:
    if pipeline is None:
        raise Conflict("derived state is switched off on this server", code="derived-state-off")
    row, outcome = override_bind(
        session, pipeline=pipeline, client_uuid=bind_id, override=body.override
    )
    return OverrideOut(
        bind=AdminBindOut.model_validate(row),
        fingerprint_version=outcome.fingerprint_version,
        fingerprints_changed=outcome.fingerprints_changed,
        coverage_changed=bool(outcome.coverage_floors),
    )


@router.get(
    "/v1/buildings/{building}/floors/{floor}/bind-stats",
    response_model=BindStatsOut,
    summary="Binds per space by status",
    description="Every space of the floor with its accepted, rejected and pending binds, "
    "how many are overridden, and the rejection ratio rejected / (accepted + rejected) "
    "(null when neither).",
    responses=problems(401, 404, 422),
)
def bind_stats(
    building: Annotated[str, Path(min_length=1, max_length=200)],
    floor: Annotated[str, Path(min_length=1, max_length=200)],
    session: ReadSessionDep,
    _user: CurrentUser,
) -> BindStatsOut:
    b = get_building(session, name=building)
    f = get_floor(session, building=b, name=floor)
    return BindStatsOut(
        building=b.name,
        floor=f.name,
        spaces=[SpaceBindStats.model_validate(s) for s in svc.bind_stats(session, floor=f)],
    )
