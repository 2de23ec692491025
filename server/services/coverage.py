"""Spatial uncertainty per floor: the discrete Voronoi diagram of §3.1.1, kept in SQL.

Bound spaces (spaces with at least one accepted bind) are the sites; every accessible
space of the floor belongs to the cell of the nearest bound centroid (ties: the site whose
name sorts first). Per site ``b``: ``n(b)`` = the unbound spaces of its cell and
``r(b)`` = the distance to the farthest of them (Eq. 3.1).

The diagram itself is :class:`oil.organic.voronoi.VoronoiFloor` (the one implementation:
exact incremental ``add_site``/``remove_site``, §3.1.1 "linear in the number of spaces held
by any cells adjacent to the newly bound space"). It is stored in
``organic_voronoi_cells``, one row per space (bound or not, and its cell's site): its
:meth:`~oil.organic.voronoi.VoronoiFloor.to_state` ``{"bound": [...], "site": {space:
site}}`` as rows, read back with :func:`read_cells` and rebuilt with
:meth:`~oil.organic.voronoi.VoronoiFloor.from_state` (O(n), no distance search). A change
writes only the rows of the spaces whose cell or bound flag changed (:func:`write_cells`).
The floor's spaces are indexed in name order, so the class's "lowest index" tie rule is
the "name sorting first" rule above.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy import bindparam, delete, insert, select, update
from sqlalchemy.orm import Session
from sqlalchemy.orm.attributes import set_committed_value
from sqlalchemy.orm.util import identity_key

from oil.organic.voronoi import VoronoiFloor
from server.models import (
    BindRow,
    BuildingRow,
    FloorRow,
    OrganicFloorStateRow,
    OrganicVoronoiCellRow,
    SpaceRow,
    table,
    utcnow,
)
from server.services.organic_state import floor_state


@dataclass(frozen=True)
class FloorSpaces:
    """The floor's accessible spaces: names (sorted) and centroids (n, 2)."""

    names: tuple[str, ...]
    xy: np.ndarray

    def diagram(self, state: dict | None = None) -> VoronoiFloor:
        """The floor's Voronoi diagram from a stored state (None: nothing bound)."""
        return VoronoiFloor.from_state(self.xy, self.names, state)


def cells(vf: VoronoiFloor) -> list[dict[str, Any]]:
    """Per site (by name): centroid, ``n`` (unbound members), ``r`` (Eq. 3.1) and the
    unbound members, nearest first (ties by name): what prompting suggests."""
    res = []
    for s in np.flatnonzero(vf.bound):
        mem = vf.unbound_in_cell(int(s))
        res.append(
            {
                "site": vf.names[s],
                "centroid": [float(vf.xy[s, 0]), float(vf.xy[s, 1])],
                "n": len(mem),
                "r": round(vf.r(int(s)), 4),
                "unbound": [vf.names[m] for m in mem],
            }
        )
    return res


# --------------------------------------------------------------------------- SQL


def floor_spaces(session: Session, *, floor_id: int) -> FloorSpaces:
    """The floor's accessible spaces (Inaccessible ones take no part in coverage)."""
    rows = (
        session.connection()
        .execute(
            select(SpaceRow.name, SpaceRow.centroid_x, SpaceRow.centroid_y).where(
                SpaceRow.floor_id == floor_id, SpaceRow.category != "inaccessible"
            )
        )
        .all()
    )
    rows = sorted(rows, key=lambda r: r[0])  # Python's order (not the database collation's)
    xy = np.array([[r[1], r[2]] for r in rows], dtype=float).reshape(-1, 2)
    return FloorSpaces(tuple(r[0] for r in rows), xy)


def bound_spaces(session: Session, floor_id: int) -> set[str]:
    """Names of the floor's spaces with at least one accepted bind (the sites)."""
    return set(
        session.connection().scalars(
            select(SpaceRow.name)
            .join(BindRow, BindRow.space_id == SpaceRow.id)
            .where(SpaceRow.floor_id == floor_id, BindRow.status == "accepted")
            .distinct()
        )
    )


def _state(session: Session, floor: FloorRow) -> OrganicFloorStateRow:
    return floor_state(session, floor=floor)


_CELLS = table(OrganicVoronoiCellRow)
_Q_CELLS = select(_CELLS.c.space, _CELLS.c.site, _CELLS.c.bound).where(
    _CELLS.c.floor_id == bindparam("fid")
)
_Q_INSERT_CELL = insert(_CELLS)
_Q_UPDATE_CELL = (
    update(_CELLS)
    .where(_CELLS.c.floor_id == bindparam("fid"), _CELLS.c.space == bindparam("sp"))
    .values(site=bindparam("site"), bound=bindparam("b"))
)
_Q_DELETE_CELL = delete(_CELLS).where(
    _CELLS.c.floor_id == bindparam("fid"), _CELLS.c.space == bindparam("sp")
)


def read_cells(session: Session, *, floor_id: int) -> dict[str, Any]:
    """The floor's stored diagram as :meth:`VoronoiFloor.to_state` gives it, ``{}`` if
    none is stored."""
    rows = session.connection().execute(_Q_CELLS, {"fid": floor_id}).all()
    if not rows:
        return {}
    return {
        "bound": sorted(r.space for r in rows if r.bound),
        "site": {r.space: r.site for r in rows},
    }


def write_cells(
    session: Session, *, floor_id: int, old: dict[str, Any], new: dict[str, Any]
) -> int:
    """Store diagram ``new`` over the stored ``old`` (both as ``to_state`` gives them),
    writing only the spaces that appear, disappear or whose site or bound flag changed;
    the number of rows written."""
    old_site, new_site = old.get("site") or {}, new.get("site") or {}
    old_bound, new_bound = set(old.get("bound") or ()), set(new.get("bound") or ())
    added = [
        {"floor_id": floor_id, "space": s, "site": new_site[s], "bound": s in new_bound}
        for s in new_site.keys() - old_site.keys()
    ]
    changed = [
        {"fid": floor_id, "sp": s, "site": new_site[s], "b": s in new_bound}
        for s in new_site.keys() & old_site.keys()
        if new_site[s] != old_site[s] or (s in new_bound) != (s in old_bound)
    ]
    gone = [{"fid": floor_id, "sp": s} for s in old_site.keys() - new_site.keys()]
    conn = session.connection()
    if gone:
        conn.execute(_Q_DELETE_CELL, gone)
    if changed:
        conn.execute(_Q_UPDATE_CELL, changed)
    if added:
        conn.execute(_Q_INSERT_CELL, added)
    return len(added) + len(changed) + len(gone)


def update_floor(
    session: Session,
    *,
    floor: FloorRow,
    became_bound: Iterable[str] = (),
    became_unbound: Iterable[str] = (),
    spaces: FloorSpaces | None = None,
) -> bool:
    """Apply bound/unbound changes of the floor's spaces incrementally; bump the version.
    ``spaces``: the floor's :func:`floor_spaces` if known (a function of the plan)."""
    became_bound, became_unbound = list(became_bound), list(became_unbound)
    if not became_bound and not became_unbound:
        return False
    st = _state(session, floor)
    sp = spaces if spaces is not None else floor_spaces(session, floor_id=floor.id)
    vor = read_cells(session, floor_id=floor.id)
    if set(vor.get("site") or {}) != set(sp.names) or not vor:  # no state yet, or a new plan
        return recompute_floor(session, floor=floor, bound=bound_spaces(session, floor.id))
    vf = sp.diagram(vor)
    for s in became_unbound:
        if s in vf.index:
            vf.remove_site(s)
    for s in became_bound:
        if s in vf.index:
            vf.add_site(s)
    new = vf.to_state()
    if new == {"bound": sorted(vor.get("bound", [])), "site": vor.get("site")}:
        return False
    write_cells(session, floor_id=floor.id, old=vor, new=new)
    st.coverage_version = (st.coverage_version or 0) + 1
    st.updated_at = utcnow()
    return True


_FST = table(OrganicFloorStateRow)
_Q_COVERAGE_VERSION = select(_FST.c.coverage_version).where(_FST.c.floor_id == bindparam("fid"))
_Q_WRITE_VERSION = (
    update(_FST)
    .where(_FST.c.floor_id == bindparam("fid"))
    .values(coverage_version=bindparam("v"), updated_at=bindparam("now"))
)


def coverage_version(session: Session, *, floor_id: int) -> int | None:
    """The floor's coverage version (None: no state row), without loading its diagram."""
    v = session.connection().scalar(_Q_COVERAGE_VERSION, {"fid": floor_id})
    return None if v is None else int(v)


def write_diagram(
    session: Session, *, floor_id: int, old: dict[str, Any], diagram: VoronoiFloor, version: int
) -> None:
    """Store the floor's diagram at ``version`` over the stored ``old`` state: the changed
    cells (:func:`write_cells`) and one UPDATE of the version (a state row in the session
    gets it as committed state, its other pending changes kept)."""
    write_cells(session, floor_id=floor_id, old=old, new=diagram.to_state())
    session.connection().execute(_Q_WRITE_VERSION, {"fid": floor_id, "v": version, "now": utcnow()})
    row = session.identity_map.get(identity_key(OrganicFloorStateRow, floor_id))
    if row is not None:
        set_committed_value(row, "coverage_version", version)


def recompute_floor(session: Session, *, floor: FloorRow, bound: Iterable[str]) -> bool:
    """Full recompute (after an import or a reclassify); bumps the version on change."""
    st = _state(session, floor)
    sp = floor_spaces(session, floor_id=floor.id)
    b = sorted(set(bound) & set(sp.names))
    vor = VoronoiFloor.from_bound(sp.xy, sp.names, b).to_state()
    old = read_cells(session, floor_id=floor.id)
    if old == vor and st.coverage_version:
        return False
    write_cells(session, floor_id=floor.id, old=old, new=vor)
    st.coverage_version = (st.coverage_version or 0) + 1
    st.updated_at = utcnow()
    return True


def coverage_document(
    session: Session, *, building: BuildingRow, floor: FloorRow
) -> dict[str, Any]:
    """``GET /v1/buildings/{b}/floors/{f}/coverage``: versioned Voronoi cells of a floor."""
    st = session.get(OrganicFloorStateRow, floor.id)
    sp = floor_spaces(session, floor_id=floor.id)
    vf = sp.diagram(read_cells(session, floor_id=floor.id))
    site_of = vf.to_state()["site"]
    bound = set(vf.to_state()["bound"])
    n_all = len(sp.names)
    return {
        "building": building.name,
        "floor": floor.name,
        "version": st.coverage_version if st else 0,
        "plan_version": building.plan_version,
        "spaces": n_all,
        "bound": len(bound),
        "coverage": (len(bound) / n_all) if n_all else 0.0,
        "cells": cells(vf),
        "unassigned": sorted(n for n in sp.names if site_of.get(n) is None),
        "site_of": {n: site_of.get(n) for n in sp.names},
    }
