"""Route networks in SQL: built on every floor-plan import, stored with the plan version.

:func:`build_and_store` runs :func:`oil.routes.build.build_route_network` on the imported
plan (thesis §7.2) inside the import's transaction and keeps its GeoJSON (nodes and
edges with their properties, :meth:`oil.routes.network.RouteNetwork.to_geojson`), so the
network's version is always the plan's. A plan the builder cannot handle does not fail
the import: the row records the error and ``GET /v1/buildings/{b}/routes`` answers 409.
"""

from __future__ import annotations

import logging
import time
from typing import Any

from sqlalchemy.orm import Session

from oil.floorplan.model import Building
from server.models import BuildingRow, RouteNetworkRow, utcnow

log = logging.getLogger("oil.server")


def build_and_store(session: Session, *, row: BuildingRow, building: Building) -> RouteNetworkRow:
    """Build ``building``'s route network and store it at ``row.plan_version``."""
    from oil.routes.build import build_route_network

    t0 = time.perf_counter()
    geojson: dict[str, Any]
    summary: dict[str, Any]
    error: str | None = None
    try:
        net = build_route_network(building)
        geojson = net.to_geojson()
        summary = net.summary()
        summary["unreachable_spaces"] = net.unreachable_spaces()
    except Exception as exc:  # noqa: BLE001 - recorded, the import itself stands
        log.warning("route network build failed for %r: %r", row.name, exc)
        geojson, summary, error = {"type": "FeatureCollection", "features": []}, {}, repr(exc)
    build_s = time.perf_counter() - t0
    geojson.setdefault("properties", {})
    geojson["properties"].update(
        {"building": row.name, "plan_version": row.plan_version, "units": "m"}
    )
    net_row = session.get(RouteNetworkRow, row.id)
    if net_row is None:
        net_row = RouteNetworkRow(building_id=row.id)
        session.add(net_row)
    net_row.plan_version = row.plan_version
    net_row.geojson = geojson
    net_row.summary = _jsonable(summary)
    net_row.build_s = build_s
    net_row.error = error
    net_row.created_at = utcnow()
    return net_row


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if hasattr(v, "item"):
        return v.item()
    return v


def get_network(session: Session, *, building: BuildingRow) -> RouteNetworkRow | None:
    return session.get(RouteNetworkRow, building.id)
