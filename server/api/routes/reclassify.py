"""``POST /v1/admin/buildings/{b}/reclassify``: re-run the erroneous-bind filter over a
building (the configured filter on every space with binds: its newest
``OIL_FILTER_MAX_SPACE_BINDS`` binds, as on a new bind), then rebuild its fingerprints and
coverage, in one transaction."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from server.api.deps import AdminUser, BuildingPath, PipelineDep, SessionDep
from server.api.documents import ReclassifyOut
from server.api.responses import ADMIN, errors
from server.errors import Conflict
from server.services.buildings import get_building

router = APIRouter(prefix="/v1/admin", tags=["admin"])


@router.post(
    "/buildings/{building}/reclassify",
    response_model=ReclassifyOut,
    summary="Re-run the bind filter over a building",
    responses=errors(*ADMIN, 404, 409, s409="derived state is switched off on this server"),
)
def post_reclassify(
    building: BuildingPath,
    session: SessionDep,
    pipeline: PipelineDep,
    _admin: AdminUser,
) -> dict[str, Any]:
    """The configured filter over every space of the building with binds, then its
    fingerprints and coverage rebuilt, in one transaction. Counts: spaces examined,
    binds, status changes, statuses, fingerprints changed."""
    b = get_building(session, name=building)
    if pipeline is None:
        raise Conflict("derived state is switched off on this server", code="derived-state-off")
    try:
        out = pipeline.reclassify(session, building=b)
        session.commit()
    except BaseException:
        session.rollback()
        raise
    return out
