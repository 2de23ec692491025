"""``GET /v1/buildings/{b}/calibration``: per-device-model RSSI transforms (Eq. 4.4) onto
the building's fingerprint scale, learned from its accepted binds where models overlap
(server/services/calibration.py). Versioned by the building's fingerprint version,
cacheable by ETag (``If-None-Match`` → 304)."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request, Response
from pydantic import BaseModel, ConfigDict, Field

from server.api.deps import BuildingPath, CurrentUser, ReadSessionDep
from server.api.responses import AUTH, errors
from server.api.responses import not_modified as not_modified_doc
from server.api.routes.fingerprints import CACHE_CONTROL, etag_matches, not_modified
from server.services import calibration as svc
from server.services.buildings import get_building

router = APIRouter(prefix="/v1/buildings", tags=["calibration"])


class ModelCalibration(BaseModel):
    """``s_fingerprints = beta * s_raw + alpha`` for one device model."""

    model_config = ConfigDict(extra="forbid")

    beta: float = Field(description="slope (1 unless the building fits slopes)")
    alpha: float = Field(description="offset in dB")
    calibrated: bool = Field(
        description="false: too little overlap with other models, the identity is served"
    )
    n_pairs: int = Field(
        description="co-located (space, AP) pairs shared with other models, within 20 dB"
    )
    n_binds: int = Field(description="this model's accepted binds in the building")
    residual_db: float | None = Field(description="RMS residual of the fit (dB)")


class BuildingCalibration(BaseModel):
    """The calibration document of a building."""

    model_config = ConfigDict(extra="forbid")

    building: str
    version: int = Field(description="the building's fingerprint version it was computed at")
    scale: Literal["fingerprints"] = Field(
        description="transforms map a model's raw RSSI onto the pooled scale of the fingerprints"
    )
    slope: bool = Field(description="whether Eq. 4.4's slope is fitted (else offsets only)")
    min_pairs: int = Field(description="pairs a model needs to be calibrated")
    max_difference_db: float = Field(description="pairs differing by more are excluded")
    n_binds: int = Field(description="accepted binds the document was learned from")
    models: dict[str, ModelCalibration] = Field(
        description="by device model; a model not listed (or not calibrated): identity"
    )


@router.get(
    "/{building}/calibration",
    response_model=BuildingCalibration,
    summary="Per-device-model calibration of a building",
    responses={**not_modified_doc(), **errors(*AUTH, 404)},
)
def get_calibration(
    request: Request,
    response: Response,
    building: BuildingPath,
    session: ReadSessionDep,
    _user: CurrentUser,
    slope: Annotated[
        bool,
        Query(description="fit Eq. 4.4's slope too (default: offsets only, beta = 1)"),
    ] = svc.SLOPE,
) -> BuildingCalibration | Response:
    """Per-device-model calibration of ``building``: apply ``models[<your model>]`` to a
    scan's RSSI (``beta * rssi + alpha``) before comparing it with the building's
    fingerprints. Learned lazily from the accepted binds (co-location = same space; each
    model fitted on its per-(space, AP) means against the pooled means of the space's
    accepted binds, where other models are in the pool too; Eq. 4.4, 20 dB rule) and
    recomputed only after the building's fingerprint version changed, at most every 30 s
    per server process while binds keep arriving (``version`` says which fingerprint
    version a document was learned at). The ETag is the building and that version."""
    b = get_building(session, name=building)
    version = svc.building_version(session, building=b)
    current = svc.etag(b, version, slope)
    if etag_matches(request, current):
        return not_modified(current)
    cache = request.app.state.calibration_cache  # built in create_app
    served = svc.building_calibration(
        session, building=b, version=version, cache=cache, slope=slope
    )
    etag = svc.etag(b, served.version, slope)
    if etag_matches(request, etag):
        return not_modified(etag)
    response.headers["ETag"] = etag
    response.headers["Cache-Control"] = CACHE_CONTROL
    return BuildingCalibration.model_validate(served.doc)
