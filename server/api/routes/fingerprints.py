"""``GET /v1/fingerprints`` (versioned, ETag, ``since`` deltas) and
``GET /v1/fingerprints/nearby`` (spaces sharing the given APs, for prefetch, §2.3.1) and
``GET /v1/fingerprints/scans`` (the accepted binds' reference scans, versioned with them)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response
from fastapi.responses import JSONResponse

from oil.floorplan.limits import MAX_NAME_LENGTH
from server.api.deps import CurrentUser, SessionDep
from server.api.documents import FingerprintsOut, NearbyOut, ReferenceScansOut
from server.api.responses import AUTH, errors
from server.api.responses import not_modified as not_modified_doc
from server.api.schemas import BSSID
from server.services import fingerprints as svc
from server.services import reference_scans as ref
from server.services.buildings import get_building, get_floor

router = APIRouter(prefix="/v1/fingerprints", tags=["fingerprints"])

CACHE_CONTROL = "private, no-cache"  # cache, but revalidate with If-None-Match
#: Most BSSIDs one nearby query may name (more: 422 naming query.bssid).
MAX_NEARBY_BSSIDS = 500


def etag_matches(request: Request, etag: str) -> bool:
    """Whether the request's ``If-None-Match`` names ``etag`` (or ``*``)."""
    raw = request.headers.get("if-none-match")
    if not raw:
        return False
    tags = {t.strip().removeprefix("W/") for t in raw.split(",")}
    return "*" in tags or etag in tags


# The scope of a fingerprint read: a building, optionally one of its floors.
BuildingQuery = Annotated[
    str, Query(min_length=1, max_length=MAX_NAME_LENGTH, description="the building's name")
]
FloorQuery = Annotated[
    str | None,
    Query(min_length=1, max_length=MAX_NAME_LENGTH, description="one floor (default: all)"),
]


def not_modified(etag: str) -> Response:
    return Response(status_code=304, headers={"ETag": etag, "Cache-Control": CACHE_CONTROL})


@router.get(
    "",
    response_model=FingerprintsOut,
    summary="Fingerprints of a building or floor",
    response_description="an oil.fingerprints wire document (counts encoding)",
    responses={**not_modified_doc(), **errors(*AUTH, 404)},
)
def get_fingerprints(
    request: Request,
    session: SessionDep,
    _user: CurrentUser,
    building: BuildingQuery,
    floor: FloorQuery = None,
    since: Annotated[int, Query(ge=0, description="a version you hold: only later changes")] = 0,
) -> Any:
    """Fingerprints of a building (or one floor) in the ``oil.fingerprints`` wire form.

    ``version`` is the scope's fingerprint version; ``since=v`` returns only spaces changed
    after ``v`` and the names of spaces removed after ``v`` (merge with
    ``oil.fingerprint.wire.merge_wire``). The ETag is the scope, version and ``since``.
    """
    b = get_building(session, name=building, field="query.building")
    f = get_floor(session, building=b, name=floor, field="query.floor") if floor else None
    version = svc.scope_version(session, building=b, floor=f)
    eff_since = since if since <= version else 0
    etag = f'"fp-{b.id}-{f.id if f else "all"}-{version}-{eff_since}"'
    if etag_matches(request, etag):
        return not_modified(etag)
    doc = svc.fingerprint_document(session, building=b, floor=f, since=since)
    return JSONResponse(doc, headers={"ETag": etag, "Cache-Control": CACHE_CONTROL})


@router.get(
    "/scans",
    response_model=ReferenceScansOut,
    summary="Reference scans of a building or floor",
    response_description="an oil.reference_scans document (compressed sparse rows)",
    responses={**not_modified_doc(), **errors(*AUTH, 404)},
)
def get_reference_scans(
    request: Request,
    session: SessionDep,
    _user: CurrentUser,
    building: BuildingQuery,
    floor: FloorQuery = None,
    per_space: Annotated[
        int, Query(ge=1, le=ref.MAX_PER_SPACE, description="at most this many scans a space")
    ] = ref.DEFAULT_PER_SPACE,
) -> Any:
    """The individual scans of the scope's accepted binds (readings only: no device, user
    or time), at most ``per_space`` a space, the latest: what the default localizer's
    k-NN needs beside the fingerprints. Versioned (and ETagged) with the fingerprints."""
    b = get_building(session, name=building, field="query.building")
    f = get_floor(session, building=b, name=floor, field="query.floor") if floor else None
    version = svc.scope_version(session, building=b, floor=f)
    etag = f'"rs-{b.id}-{f.id if f else "all"}-{version}-{per_space}"'
    if etag_matches(request, etag):
        return not_modified(etag)
    doc = ref.reference_scan_document(session, building=b, floor=f, per_space=per_space)
    return JSONResponse(doc, headers={"ETag": etag, "Cache-Control": CACHE_CONTROL})


@router.get(
    "/nearby",
    response_model=NearbyOut,
    summary="Spaces and floors that hear given access points",
    responses=errors(*AUTH),
)
def nearby(
    session: SessionDep,
    _user: CurrentUser,
    bssid: Annotated[
        list[BSSID],
        Query(
            min_length=1,
            max_length=MAX_NEARBY_BSSIDS,
            description=f"a BSSID heard (repeat the parameter; at most {MAX_NEARBY_BSSIDS})",
        ),
    ],
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
) -> dict[str, Any]:
    """Spaces whose fingerprints contain any of the given BSSIDs, most shared first, and
    the floors they are on with their versions (what a client should prefetch)."""
    spaces = svc.nearby_spaces(session, bssids=bssid, limit=limit)
    floors: dict[tuple[str, str | None], dict[str, Any]] = {}
    for s in spaces:
        key = (s["building"], s["floor"])
        fl = floors.setdefault(
            key,
            {
                "building": s["building"],
                "floor": s["floor"],
                "version": s["floor_version"],
                "spaces": 0,
                "max_shared": 0,
            },
        )
        fl["spaces"] += 1
        fl["max_shared"] = max(fl["max_shared"], s["shared"])
    ranked = sorted(floors.values(), key=lambda f: (-f["max_shared"], -f["spaces"]))
    return {"bssids": len(set(bssid)), "spaces": spaces, "floors": ranked}
