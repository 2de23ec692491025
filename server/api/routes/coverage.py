"""``GET /v1/buildings/{b}/floors/{f}/coverage``: the floor's discrete Voronoi diagram
(§3.1.1): per bound space its unbound cell members, n(b) and r(b) (Eq. 3.1). Versioned
(the version increases whenever the diagram changes) and cacheable by ETag."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

from server.api.deps import BuildingPath, CurrentUser, FloorPath, SessionDep
from server.api.documents import CoverageOut
from server.api.responses import AUTH, errors
from server.api.responses import not_modified as not_modified_doc
from server.api.routes.fingerprints import CACHE_CONTROL, etag_matches, not_modified
from server.models import OrganicFloorStateRow
from server.services.buildings import get_building, get_floor
from server.services.coverage import coverage_document

router = APIRouter(prefix="/v1/buildings", tags=["coverage"])


@router.get(
    "/{building}/floors/{floor}/coverage",
    response_model=CoverageOut,
    summary="A floor's Voronoi coverage",
    responses={**not_modified_doc(), **errors(*AUTH, 404)},
)
def get_coverage(
    request: Request,
    building: BuildingPath,
    floor: FloorPath,
    session: SessionDep,
    _user: CurrentUser,
) -> Any:
    """Per bound space its Voronoi cell of unbound spaces, n(b) and r(b) (Eq. 3.1): where
    a bind would help most. Cacheable: ``If-None-Match`` → 304."""
    b = get_building(session, name=building)
    f = get_floor(session, building=b, name=floor)
    st = session.get(OrganicFloorStateRow, f.id)
    version = st.coverage_version if st else 0
    etag = f'"cov-{f.id}-{version}-{b.plan_version}"'
    if etag_matches(request, etag):
        return not_modified(etag)
    doc = coverage_document(session, building=b, floor=f)
    return JSONResponse(doc, headers={"ETag": etag, "Cache-Control": CACHE_CONTROL})
