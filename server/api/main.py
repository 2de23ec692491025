"""Assembles the routers (and nothing else)."""

from __future__ import annotations

from fastapi import APIRouter

from server.api.routes import (
    admin,
    binds,
    buildings,
    calibration,
    coverage,
    fingerprints,
    health,
    reclassify,
    routes,
    scans,
)

api_router = APIRouter()
for _module in (
    health,
    scans,
    binds,
    buildings,
    admin,
    fingerprints,  # derived state: fingerprints, route networks, coverage, reclassify
    routes,
    coverage,
    reclassify,
    calibration,  # per-device-model calibration (§4.4.1)
):
    api_router.include_router(_module.router)
