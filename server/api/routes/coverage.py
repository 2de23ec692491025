"""``GET /v1/buildings/{b}/floors/{f}/coverage``: the floor's discrete Voronoi diagram
(§3.1.1): per bound space its unbound cell members, n(b) and r(b) (Eq. 3.1). Versioned
(the version increases whenever the diagram changes) and cacheable by ETag."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path, Request
from fastapi.responses import JSONResponse

from server.api.deps import CurrentUser, SessionDep
from server.api.routes.fingerprints import CACHE_CONTROL, etag_matches, not_modified
from server.models import OrganicFloorStateRow
from server.services.buildings import get_building, get_floor
from server.services.coverage import coverage_document

router = APIRouter(prefix="/v1/buildings", tags=["coverage"])


@router.get("/{building}/floors/{floor}/coverage", responses={304: {"description": "not modified"}})
def get_coverage(
    request: Request,
    building: Annotated[str, Path(min_length=1, max_length=200)],
    floor: Annotated[str, Path(min_length=1, max_length=200)],
    session: SessionDep,
    _user: CurrentUser,
) -> Any:
    b = get_building(session, name=building)
    f = get_floor(session, building=b, name=floor)
    st = session.get(OrganicFloorStateRow, f.id)
    version = st.coverage_version if st else 0
    etag = f'"cov-{f.id}-{version}-{b.plan_version}"'
    if etag_matches(request, etag):
        return not_modified(etag)
    doc = coverage_document(session, building=b, floor=f)
    return JSONResponse(doc, headers={"ETag": etag, "Cache-Control": CACHE_CONTROL})
