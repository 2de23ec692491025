"""Probes (no auth): ``GET /healthz`` (liveness: the process answers; never touches the
database), ``GET /readyz`` (readiness: the database answered within a second, at this
server's schema revision) and
``GET /metrics`` (Prometheus text format)."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from fastapi.responses import JSONResponse

from server.api.documents import HealthOut, ReadyOut
from server.api.responses import errors
from server.metrics import CONTENT_TYPE_LATEST
from server.problems import Problem, problem_response

router = APIRouter(tags=["health"])

READY_TIMEOUT_S = 1.0


@router.get("/healthz", response_model=HealthOut, summary="Liveness", responses=errors())
async def healthz() -> HealthOut:
    """200 while the process serves requests (the database is not consulted: see
    ``/readyz``)."""
    return HealthOut(status="ok")


@router.get(
    "/readyz",
    response_model=ReadyOut,
    summary="Readiness",
    responses=errors(s503="the database is unreachable or did not answer in 1 s"),
)
async def readyz(request: Request) -> JSONResponse:
    """200 if the database answered within a second and is at this server's schema
    revision; else 503 with ``Retry-After``, within that second."""
    why = await request.app.state.readiness.check(READY_TIMEOUT_S)
    if why is None:
        return JSONResponse(ReadyOut(status="ready", database="ok").model_dump())
    return problem_response(
        503,
        detail=why,
        instance=request.url.path,
        code="not-ready",
        headers={"Retry-After": "1"},
    )


@router.get("/metrics", include_in_schema=False)
async def metrics(request: Request) -> Response:
    registry = request.app.state.metrics
    if registry is None:
        raise Problem(404, "metrics are switched off (OIL_METRICS=false)")
    return Response(registry.render(), media_type=CONTENT_TYPE_LATEST)
