"""The floors' Voronoi diagrams kept in memory between binds (§3.1.1).

A bind that changes which spaces are bound updates its floor's diagram incrementally
(:meth:`oil.organic.voronoi.VoronoiFloor.add_site` / ``remove_site``) and writes only the
spaces whose cell changed. The diagram stored in ``organic_voronoi_cells`` is read (and
rebuilt with ``from_state``) only when the
pipeline does not hold the floor's diagram at the stored ``coverage_version``: a diagram
enters :class:`DiagramMemo` only once the transaction that wrote it has committed (or, if
unchanged, as read), keyed by floor, plan version and coverage version, so a diagram of
another process's commit, of a rolled-back transaction or of an older plan is never used.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
from sqlalchemy.orm import Session

from oil.organic.voronoi import VoronoiFloor
from server.models import FloorRow
from server.services import coverage as cov
from server.services.coverage import FloorSpaces
from server.services.organic_state import floor_state


@dataclass(frozen=True)
class Diagram:
    """A floor's diagram as of (plan version, coverage version)."""

    floor_id: int
    plan_version: int
    version: int
    diagram: VoronoiFloor


class DiagramMemo:
    """Committed diagrams by floor; :meth:`take` hands one out to a single transaction."""

    def __init__(self) -> None:
        self._held: dict[int, Diagram] = {}
        self._lock = threading.Lock()

    def take(self, floor_id: int, plan_version: int, version: int) -> VoronoiFloor | None:
        with self._lock:
            d = self._held.pop(floor_id, None)
        if d is None or d.plan_version != plan_version or d.version != version:
            return None
        return d.diagram

    def put(self, d: Diagram) -> None:
        with self._lock:
            held = self._held.get(d.floor_id)
            if held is None or (held.plan_version, held.version) <= (d.plan_version, d.version):
                self._held[d.floor_id] = d


def update_floor(
    session: Session,
    *,
    memo: DiagramMemo,
    floor: FloorRow,
    spaces: FloorSpaces,
    plan_version: int,
    became_bound: list[str],
    became_unbound: list[str],
) -> Diagram | None:
    """Apply bound/unbound changes to the floor's diagram and store it at the next
    coverage version; the new diagram (to :meth:`DiagramMemo.put` after commit), or None
    if nothing changed."""
    version = cov.coverage_version(session, floor_id=floor.id)
    vf = memo.take(floor.id, plan_version, version) if version is not None else None
    if vf is None:
        st = floor_state(session, floor=floor)
        vor = cov.read_cells(session, floor_id=floor.id)
        if set(vor.get("site") or {}) != set(spaces.names) or not vor:
            # No state yet, or a new plan: recomputed in full (the next bind reads it).
            cov.recompute_floor(session, floor=floor, bound=cov.bound_spaces(session, floor.id))
            return None
        vf, version = spaces.diagram(vor), int(st.coverage_version or 0)
    before = vf.bound.copy()
    old = vf.to_state()
    for s in became_unbound:
        if s in vf.index:
            vf.remove_site(s)
    for s in became_bound:
        if s in vf.index:
            vf.add_site(s)
    assert version is not None
    if np.array_equal(before, vf.bound):  # (the diagram is a function of the bound set)
        memo.put(Diagram(floor.id, plan_version, version, vf))
        return None
    cov.write_diagram(session, floor_id=floor.id, old=old, diagram=vf, version=version + 1)
    return Diagram(floor.id, plan_version, version + 1, vf)
