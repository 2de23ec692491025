"""Per-plan data of the bind pipeline: functions of a building's plan alone, memoised per
(building, plan version) — every re-import bumps the version.

The neighbour graph is :func:`oil.organic.bind_store.neighbour_graph` (same floor within
the radius, or linked by a horizontal portal; nearest first, ties by name), computed once
per plan and radius for the whole building.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from sqlalchemy.orm import Session

from oil.organic.bind_store import neighbour_graph
from server.models import BuildingRow, FloorRow
from server.organic import queries as q
from server.services.coverage import FloorSpaces, floor_spaces


class PlanMemo:
    """``load()`` results keyed by (what, building, plan version); cleared when full."""

    def __init__(self, max_entries: int = 10_000) -> None:
        self.max_entries = max_entries
        self._data: dict[tuple[Any, ...], Any] = {}
        self._lock = threading.Lock()

    def get(
        self, session: Session, key: tuple[Any, ...], building_id: int, load: Callable[[], Any]
    ) -> Any:
        b = session.get(BuildingRow, building_id)
        full = (*key, building_id, b.plan_version if b else -1)
        with self._lock:
            hit = self._data.get(full)
        if hit is None:
            hit = load()
            with self._lock:
                if len(self._data) >= self.max_entries:
                    self._data.clear()
                self._data[full] = hit
        return hit

    def neighbours(
        self, session: Session, *, building_id: int, space_id: int, radius: float
    ) -> list[int]:
        """The neighbours of a space, nearest first (ids)."""
        graph = self.get(
            session,
            ("neighbours", float(radius)),
            building_id,
            lambda: plan_neighbours(session, building_id=building_id, radius=radius),
        )
        return list(graph.get(space_id, ()))

    def floor_names(self, session: Session, building_id: int) -> dict[int, str]:
        """``{floor id: name}`` of a building."""
        return self.get(
            session,
            ("floor_names",),
            building_id,
            lambda: dict(session.connection().execute(q.FLOOR_NAMES, {"bid": building_id}).all()),
        )

    def floor_spaces(self, session: Session, floor: FloorRow) -> FloorSpaces:
        """The floor's accessible spaces, names and centroids (coverage's sites)."""
        return self.get(
            session,
            ("floor_spaces", floor.id),
            floor.building_id,
            lambda: floor_spaces(session, floor_id=floor.id),
        )

    def floors(self, session: Session, building_id: int) -> list[int]:
        """Floor ids of a building, in id order."""
        return self.get(
            session,
            ("floors",),
            building_id,
            lambda: list(session.connection().scalars(q.FLOORS, {"bid": building_id})),
        )


def plan_neighbours(
    session: Session, *, building_id: int, radius: float
) -> dict[int, tuple[int, ...]]:
    """Every space's neighbours (ids, nearest first) by :func:`neighbour_graph`."""
    conn = session.connection()
    rows = conn.execute(q.PLAN_SPACES, {"bid": building_id}).all()
    name = {sid: n for sid, n, _, _, _ in rows}
    ids = {n: sid for sid, n in name.items()}
    graph = neighbour_graph(
        {n: (x, y) for _, n, _, x, y in rows},
        {n: fid for _, n, fid, _, _ in rows},
        radius,
        [(name[a], name[b]) for a, b in conn.execute(q.PLAN_LINKS, {"bid": building_id}).all()],
    )
    return {ids[s]: tuple(ids[n] for n in near) for s, near in graph.items()}
