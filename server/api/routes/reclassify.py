"""``POST /v1/admin/buildings/{b}/reclassify``: re-run the erroneous-bind filter over a
building (the configured filter on every space with binds: its newest
``OIL_FILTER_MAX_SPACE_BINDS`` binds, as on a new bind), then rebuild its fingerprints and
coverage, in one transaction."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path

from server.api.deps import AdminUser, PipelineDep, SessionDep
from server.errors import Conflict
from server.services.buildings import get_building

router = APIRouter(prefix="/v1/admin", tags=["admin"])


@router.post("/buildings/{building}/reclassify")
def post_reclassify(
    building: Annotated[str, Path(min_length=1, max_length=200)],
    session: SessionDep,
    pipeline: PipelineDep,
    _admin: AdminUser,
) -> dict[str, Any]:
    """Counts: spaces examined, binds, status changes, statuses, fingerprints changed."""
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
