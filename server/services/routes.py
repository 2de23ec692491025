"""Route networks in SQL: built on every floor-plan import, stored with the plan version.

:func:`build` runs :func:`oil.routes.build.build_route_network` on the parsed
plan (thesis §7.2) before the import's transaction begins (seconds for a large plan: not
under the database's locks), and the import's transaction stores its GeoJSON (nodes and
edges with their properties, :meth:`oil.routes.network.RouteNetwork.to_geojson`) with
the plan, so the network's version is always the plan's. A plan the builder cannot
handle does not fail the import: the row records the error and
``GET /v1/buildings/{b}/routes`` answers 409.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session

from oil.floorplan.model import Building
from server.models import BuildingRow, RouteNetworkRow, utcnow

log = logging.getLogger("oil.server")


@dataclass(frozen=True)
class BuiltNetwork:
    """A route network built from a plan, ready to store (or the builder's error)."""

    geojson: dict[str, Any]
    summary: dict[str, Any]
    build_s: float
    error: str | None = None


def build(building: Building) -> BuiltNetwork:
    """Build ``building``'s route network (no database: run it outside transactions)."""
    from oil.routes.build import build_route_network

    t0 = time.perf_counter()
    try:
        net = build_route_network(building)
        summary = net.summary()
        summary["unreachable_spaces"] = net.unreachable_spaces()
        return BuiltNetwork(net.to_geojson(), summary, time.perf_counter() - t0)
    except Exception as exc:  # noqa: BLE001 - recorded, the import itself stands
        log.warning("route network build failed for %r: %r", building.name, exc)
        empty = {"type": "FeatureCollection", "features": []}
        return BuiltNetwork(empty, {}, time.perf_counter() - t0, repr(exc))


def store(session: Session, *, row: BuildingRow, built: BuiltNetwork) -> RouteNetworkRow:
    """Store a built network at ``row.plan_version`` (replacing the building's previous one)."""
    geojson = dict(built.geojson)
    geojson["properties"] = {
        **geojson.get("properties", {}),
        "building": row.name,
        "plan_version": row.plan_version,
        "units": "m",
    }
    net_row = session.get(RouteNetworkRow, row.id)
    if net_row is None:
        net_row = RouteNetworkRow(building_id=row.id)
        session.add(net_row)
    net_row.plan_version = row.plan_version
    net_row.geojson = geojson
    net_row.summary = _jsonable(built.summary)
    net_row.build_s = built.build_s
    net_row.error = built.error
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


def floor_subset(doc: dict[str, Any], floor: str) -> dict[str, Any]:
    """A route-network GeoJSON cut to one floor: its nodes and the edges with an end on it
    (``floor`` or ``floor_to``); ids and properties unchanged."""
    feats = []
    for feat in doc.get("features", ()):
        p = feat.get("properties") or {}
        if p.get("feature_type") == "node":
            keep = p.get("floor") == floor
        else:
            keep = floor in (p.get("floor"), p.get("floor_to"))
        if keep:
            feats.append(feat)
    props = {**(doc.get("properties") or {}), "floor": floor}
    return {**doc, "features": feats, "properties": props}
