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
