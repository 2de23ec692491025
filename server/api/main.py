"""Assembles the routers (and nothing else)."""

from __future__ import annotations

from fastapi import APIRouter

from server.api.routes import (
    access_points,
    admin,
    bind_review,
    binds,
    buildings,
    calibration,
    coverage,
    devices,
    fingerprints,
    health,
    me,
    positions,
    reclassify,
    routes,
    scans,
    surveys,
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
    me,  # the web map's: who am I, bind review, positions, access points
    bind_review,
    positions,
    devices,
    access_points,
    surveys,  # survey walks and the cell fingerprints they teach (issue 13 §3)
):
    api_router.include_router(_module.router)
