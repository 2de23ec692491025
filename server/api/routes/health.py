"""``GET /healthz``: liveness and database reachability (no auth)."""

from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import text

from server.api.deps import ReadSessionDep
from server.api.documents import HealthOut
from server.api.responses import errors

router = APIRouter(tags=["health"])


@router.get(
    "/healthz",
    response_model=HealthOut,
    summary="Liveness and database reachability",
    responses=errors(),
)
def healthz(session: ReadSessionDep) -> HealthOut:
    """``{"status": "ok"}`` when the server answers and its database does."""
    session.execute(text("SELECT 1"))
    return HealthOut(status="ok")
