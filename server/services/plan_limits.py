"""Bounded floor-plan imports: sanity checks before any geometry work, and a time and
memory budget for the route-network build.

:func:`check_document` scans the raw JSON document (OIL GeoJSON, mall GeoJSON) before it
is parsed into geometry: every coordinate finite and in range (mall: longitude/latitude;
OIL GeoJSON: within ``±max_coordinate`` metres, loose enough for projected coordinates
such as the thesis plans' state-plane feet) and at most ``max_vertices`` positions.
:func:`check_building` applies the same bounds to the parsed plan of any format (thesis
XML scaled by its units included), and bounds each floor's extent (``max_extent``: what
the route network's triangulation costs grows with), before its route network is built.

:func:`build_routes` builds the route network (thesis §7.2) in the request's thread for a
small plan and, for a plan of ``isolate_vertices`` or more, in a child process with an
address-space limit, killed when it exceeds its time: the import then fails with a 422
problem ``route-build-budget`` instead of pinning a core (a triangulation of a plan with
wild coordinates ran for minutes and grew to 1.9 GB) and holding up shutdown. The child is
forked from a fork server that has the route builder imported already (:func:`_context`):
the first large import of a process starts that server (what a spawned child cost every
build: 1-3 s of imports), the later ones fork from it.
"""

from __future__ import annotations

import json
import logging
import math
import multiprocessing
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from oil.floorplan.model import Building
from server.errors import InvalidInput
from server.services import routes

log = logging.getLogger("oil.server")

#: Child processes building a route network now (killed on abandon_builds()).
_CHILDREN: set[Any] = set()
_CHILDREN_LOCK = threading.Lock()


@dataclass(frozen=True)
class PlanLimits:
    max_coordinate: float = 10_000_000.0
    max_extent: float = 5_000.0
    max_vertices: int = 2_000_000
    build_seconds: float = 120.0
    build_memory_mb: int = 2048
    isolate_vertices: int = 5_000
    #: A zipped plan's members: each at most this many bytes inflated (the body limit),
    #: all together four times that (server/services/mall_zip.py).
    zip_member_bytes: int = 16 * 1024 * 1024

    @classmethod
    def from_settings(cls, s: Any) -> PlanLimits:
        return cls(
            max_coordinate=s.plan_max_coordinate,
            max_extent=s.plan_max_extent,
            max_vertices=s.plan_max_vertices,
            build_seconds=s.route_build_seconds,
            build_memory_mb=s.route_build_memory_mb,
            isolate_vertices=s.route_build_isolate_vertices,
            zip_member_bytes=s.max_body_bytes,
        )


class PlanTooLarge(InvalidInput):
    """A plan beyond the limits (422)."""


#: The keys leading to geometry; other members (``properties`` included, whose points may
#: be in another frame) are not coordinates of the plan.
_GEOMETRY_KEYS = ("features", "geometry", "geometries", "coordinates")


def _positions(node: Any, path: str) -> Iterator[tuple[str, list[Any]]]:
    """Every GeoJSON position (a list of 2-3 numbers) in the geometries under ``node``,
    with its path."""
    stack = [(node, path)]
    while stack:
        item, where = stack.pop()
        if isinstance(item, dict):
            stack.extend((item[k], f"{where}.{k}") for k in _GEOMETRY_KEYS if k in item)
        elif isinstance(item, list):
            if 2 <= len(item) <= 3 and all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in item
            ):
                yield where, item
            else:
                stack.extend((v, f"{where}.{i}") for i, v in enumerate(item))


def check_document(data: bytes, fmt: str, limits: PlanLimits) -> None:
    """422 for a JSON plan with a non-finite, out-of-range coordinate or too many vertices
    (no geometry is built before this)."""
    if fmt not in ("geojson", "mall"):
        return
    try:
        doc = json.loads(data)
    except (ValueError, RecursionError):
        return  # the parser reports malformed JSON with its position, or its nesting
    lon_lat = fmt == "mall"
    bound = limits.max_coordinate
    for n, (where, pos) in enumerate(_positions(doc, "body"), 1):
        try:
            x, y = float(pos[0]), float(pos[1])
            finite = all(math.isfinite(float(v)) for v in pos)
        except OverflowError:  # an integer beyond a float's range (JSON allows any)
            raise PlanTooLarge(
                f"{where}: a coordinate of {max(len(str(abs(v))) for v in pos)} digits is "
                "beyond any plan's range",
                field=where,
            ) from None
        if not finite:
            raise PlanTooLarge(f"{where}: coordinate {pos} is not finite", field=where)
        if lon_lat and not (-180.0 <= x <= 180.0 and -90.0 <= y <= 90.0):
            raise PlanTooLarge(f"{where}: [{x:g}, {y:g}] is not a longitude/latitude", field=where)
        if not lon_lat and max(abs(x), abs(y)) > bound:
            raise PlanTooLarge(
                f"{where}: coordinate [{x:g}, {y:g}] beyond ±{bound:.0f} m "
                "(OIL_PLAN_MAX_COORDINATE)",
                field=where,
            )
        if n > limits.max_vertices:
            raise PlanTooLarge(
                f"the plan has more than {limits.max_vertices} vertices (OIL_PLAN_MAX_VERTICES)",
                field="body",
            )


def vertex_count(building: Building) -> int:
    return sum(
        len(s.polygon.exterior.coords)
        for f in building.floors
        for s in f.spaces
        if s.polygon is not None
    )


def check_building(building: Building, limits: PlanLimits) -> int:
    """422 for a parsed plan beyond the coordinate or vertex limits; its vertex count."""
    bound = limits.max_coordinate
    for f in building.floors:
        for s in f.spaces:
            pts = (
                [s.centroid] if s.polygon is None else [s.polygon.bounds[:2], s.polygon.bounds[2:]]
            )
            for x, y in pts:
                if not (math.isfinite(x) and math.isfinite(y)) or max(abs(x), abs(y)) > bound:
                    raise PlanTooLarge(
                        f"space {s.name!r} on floor {f.name!r}: coordinates beyond ±{bound:.0f} m "
                        "(OIL_PLAN_MAX_COORDINATE)",
                        field="body",
                        extra={"space": s.name},
                    )
    _check_extents(building, limits.max_extent)
    n = vertex_count(building)
    if n > limits.max_vertices:
        raise PlanTooLarge(
            f"the plan has {n} vertices, more than {limits.max_vertices} (OIL_PLAN_MAX_VERTICES)",
            field="body",
        )
    return n


def _check_extents(building: Building, max_extent: float) -> None:
    """422 for a floor wider or deeper than ``max_extent`` metres."""
    for f in building.floors:
        boxes = [s.polygon.bounds for s in f.spaces if s.polygon is not None]
        if not boxes:
            continue
        lo_x, lo_y = min(b[0] for b in boxes), min(b[1] for b in boxes)
        hi_x, hi_y = max(b[2] for b in boxes), max(b[3] for b in boxes)
        size = max(hi_x - lo_x, hi_y - lo_y)
        if size > max_extent:
            raise PlanTooLarge(
                f"floor {f.name!r} spans {size:.0f} m, more than {max_extent:g} m "
                "(OIL_PLAN_MAX_EXTENT)",
                field="body",
                extra={"floor": f.name},
            )


def _child(conn: Any, building: Building, memory_mb: int) -> None:  # pragma: no cover - child
    import resource

    limit = memory_mb * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_DATA, (limit, limit))
    try:
        built = routes.build(building)
        # the builder records its errors; running out of the budget is not one of the plan's
        if built.error is not None and ("MemoryError" in built.error or "bad_alloc" in built.error):
            raise MemoryError(built.error)
        conn.send(("ok", built))
    except MemoryError:
        conn.send(("memory", None))
    finally:
        conn.close()


def _budget_problem(detail: str) -> PlanTooLarge:
    return PlanTooLarge(detail, field="body", code="route-build-budget")


#: What a route-build child imports: once, in the fork server, rather than in each child.
_PRELOAD = ("server.services.plan_limits", "oil.routes.build")


def _context() -> Any:
    """``forkserver`` where there is one (POSIX): each child is forked from a server process
    started at the first build, single-threaded, that has imported :data:`_PRELOAD`, so a
    later child starts in milliseconds instead of importing the server's modules again (1-3
    s a build with ``spawn``). Both are safe from a threaded server; ``spawn`` elsewhere.
    The server is not started with the app: on a busy machine its imports would compete
    with the first import's parsing (measured: docs/floorplans.md, "Import cost")."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")  # pragma: no cover - not on Linux
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(_PRELOAD))
    return ctx


def build_routes(building: Building, limits: PlanLimits, vertices: int) -> routes.BuiltNetwork:
    """:func:`server.services.routes.build` within the budget (see the module doc)."""
    if vertices < limits.isolate_vertices:
        return routes.build(building)
    ctx = _context()
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(send, building, limits.build_memory_mb), daemon=True)
    with _CHILDREN_LOCK:
        _CHILDREN.add(proc)
    try:
        proc.start()
        send.close()
        if not recv.poll(limits.build_seconds):
            raise _budget_problem(
                f"the route network was not built within {limits.build_seconds:g} s "
                "(OIL_ROUTE_BUILD_SECONDS); the plan was not imported"
            )
        try:
            kind, value = recv.recv()
        except EOFError:
            kind, value = "died", None
        if kind == "ok":
            return value
        raise _budget_problem(
            f"building the route network needed more than {limits.build_memory_mb} MiB "
            "(OIL_ROUTE_BUILD_MEMORY_MB); the plan was not imported"
        )
    finally:
        recv.close()
        if proc.is_alive():
            proc.kill()
        proc.join(5)
        with _CHILDREN_LOCK:
            _CHILDREN.discard(proc)


def abandon_builds() -> int:
    """Kill every route build still running (shutdown); how many."""
    with _CHILDREN_LOCK:
        live = [p for p in _CHILDREN if p.is_alive()]
    for p in live:
        p.kill()
    return len(live)
