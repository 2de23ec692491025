"""Assembles the routers (and nothing else)."""

from __future__ import annotations

from fastapi import APIRouter

from server.api.routes import admin, binds, buildings, health, scans

api_router = APIRouter()
api_router.include_router(health.router)
api_router.include_router(scans.router)
api_router.include_router(binds.router)
api_router.include_router(buildings.router)
api_router.include_router(admin.router)

# Derived state (issues 3-5): fingerprints, route networks, coverage, reclassify.
from server.api.routes import coverage, fingerprints, reclassify, routes

api_router.include_router(fingerprints.router)
api_router.include_router(routes.router)
api_router.include_router(coverage.router)
api_router.include_router(reclassify.router)

# Per-device-model calibration (issue 3, §4.4.1).
from server.api.routes import calibration

api_router.include_router(calibration.router)
