"""Spatial uncertainty per floor: the discrete Voronoi diagram of §3.1.1, kept in SQL.

Bound spaces (spaces with at least one accepted bind) are the sites; every accessible
space of the floor belongs to the cell of the nearest bound centroid (ties: the site whose
name sorts first). Per site ``b``: ``n(b)`` = the unbound spaces of its cell and
``r(b)`` = the distance to the farthest of them (Eq. 3.1).

The diagram is stored in ``organic_floor_state.voronoi`` as ``{"bound": [...],
"site": {space: site}}`` and updated incrementally (§3.1.1: "linear in the number of
spaces held by any cells adjacent to the newly bound space"):

* a space becomes bound: only cells whose site ``s`` lies within ``2 r_all(s)`` of the
  new site can lose spaces to it (a member ``l`` switching has ``d(l, b) < d(l, s) <=
  r_all(s)``, so ``d(s, b) < 2 r_all(s)``, with ``r_all`` the radius over all members);
  only their members are compared;
* a space loses its last accepted bind: only the members of its cell are reassigned.

:func:`full_voronoi` is the from-scratch reference; the tests check that any sequence of
incremental updates equals it. The state is pure data; the functions at the top are pure.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from server.models import BindRow, BuildingRow, FloorRow, OrganicFloorStateRow, SpaceRow, utcnow

# --------------------------------------------------------------------------- pure core


@dataclass(frozen=True)
class FloorSpaces:
    """The floor's accessible spaces: names (sorted) and centroids (n, 2)."""

    names: tuple[str, ...]
    xy: np.ndarray

    def index(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.names)}


def full_voronoi(spaces: FloorSpaces, bound: Iterable[str]) -> dict[str, str | None]:
    """Every space → the nearest bound space (None when nothing is bound)."""
    idx = spaces.index()
    sites = sorted(s for s in set(bound) if s in idx)
    if not sites:
        return {n: None for n in spaces.names}
    sxy = spaces.xy[[idx[s] for s in sites]]
    d = np.linalg.norm(spaces.xy[:, None, :] - sxy[None, :, :], axis=2)
    best = np.argmin(d, axis=1)  # first minimum = the site name sorting first
    return {n: sites[int(b)] for n, b in zip(spaces.names, best, strict=True)}


def add_site(
    spaces: FloorSpaces, site_of: dict[str, str | None], bound: set[str], new: str
) -> dict[str, str | None]:
    """Incremental update when ``new`` becomes bound (returns the new assignment)."""
    idx = spaces.index()
    if new in bound or new not in idx:
        return site_of
    out = dict(site_of)
    p = spaces.xy[idx[new]]
    if not bound:
        bound.add(new)
        return {n: new for n in spaces.names}
    # Cells that can lose members: site s with d(s, new) < 2 * r_all(s) (see module doc).
    members: dict[str, list[int]] = {}
    for n, s in site_of.items():
        if s is not None and n in idx:
            members.setdefault(s, []).append(idx[n])
    cand: list[int] = []
    for s, m in members.items():
        sxy = spaces.xy[idx[s]]
        r_all = float(np.linalg.norm(spaces.xy[m] - sxy, axis=1).max())
        if float(np.linalg.norm(p - sxy)) <= 2.0 * r_all + 1e-9:
            cand.extend(m)
    cand.append(idx[new])
    c = np.asarray(sorted(set(cand)))
    cur = [site_of.get(spaces.names[i]) for i in c]
    cxy = spaces.xy[c]
    d_cur = np.linalg.norm(cxy - spaces.xy[[idx[s] for s in cur]], axis=1)
    d_new = np.linalg.norm(cxy - p, axis=1)
    switch = (d_new < d_cur) | ((d_new == d_cur) & np.array([new < s for s in cur]))
    for i in c[switch]:
        out[spaces.names[int(i)]] = new
    bound.add(new)
    return out


def remove_site(
    spaces: FloorSpaces, site_of: dict[str, str | None], bound: set[str], gone: str
) -> dict[str, str | None]:
    """Incremental update when ``gone`` loses its last accepted bind."""
    if gone not in bound:
        return site_of
    bound.discard(gone)
    out = dict(site_of)
    cell = [n for n, s in site_of.items() if s == gone]
    if not bound:
        return {n: None for n in spaces.names}
    idx = spaces.index()
    sites = sorted(bound & set(idx))
    sxy = spaces.xy[[idx[s] for s in sites]]
    cxy = spaces.xy[[idx[n] for n in cell]]
    d = np.linalg.norm(cxy[:, None, :] - sxy[None, :, :], axis=2)
    for n, b in zip(cell, np.argmin(d, axis=1), strict=True):
        out[n] = sites[int(b)]
    return out


def cells(
    spaces: FloorSpaces, site_of: Mapping[str, str | None], bound: set[str]
) -> list[dict[str, Any]]:
    """Per site: centroid, ``n`` (unbound members), ``r`` (Eq. 3.1) and the unbound
    members, nearest first."""
    idx = spaces.index()
    out: dict[str, list[str]] = {s: [] for s in sorted(bound) if s in idx}
    for n in spaces.names:
        s = site_of.get(n)
        if s is not None and s in out and n not in bound:
            out[s].append(n)
    res = []
    for s, mem in out.items():
        sxy = spaces.xy[idx[s]]
        d = np.linalg.norm(spaces.xy[[idx[m] for m in mem]] - sxy, axis=1) if mem else None
        r = float(d.max()) if d is not None else 0.0
        if d is not None:  # nearest first (ties by name): what prompting suggests
            mem = [mem[i] for i in np.lexsort((np.arange(len(mem)), np.round(d, 9)))]
        res.append(
            {
                "site": s,
                "centroid": [float(sxy[0]), float(sxy[1])],
                "n": len(mem),
                "r": round(r, 4),
                "unbound": mem,
            }
        )
    return res


# --------------------------------------------------------------------------- SQL


def floor_spaces(session: Session, *, floor_id: int) -> FloorSpaces:
    """The floor's accessible spaces (Inaccessible ones take no part in coverage)."""
    rows = session.connection().execute(
        select(SpaceRow.name, SpaceRow.centroid_x, SpaceRow.centroid_y)
        .where(SpaceRow.floor_id == floor_id, SpaceRow.category != "inaccessible")
        .order_by(SpaceRow.name)
    ).all()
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
    from server.services.fingerprints import floor_state

    return floor_state(session, floor=floor)


def update_floor(
    session: Session,
    *,
    floor: FloorRow,
    became_bound: Iterable[str] = (),
    became_unbound: Iterable[str] = (),
) -> bool:
    """Apply bound/unbound changes of the floor's spaces incrementally; bump the version."""
    became_bound, became_unbound = list(became_bound), list(became_unbound)
    if not became_bound and not became_unbound:
        return False
    st = _state(session, floor)
    sp = floor_spaces(session, floor_id=floor.id)
    vor = st.voronoi or {}
    bound = set(vor.get("bound", []))
    site_of: dict[str, str | None] = dict(vor.get("site", {}))
    if set(site_of) != set(sp.names) or not vor:  # no state yet, or a new plan
        return recompute_floor(session, floor=floor, bound=bound_spaces(session, floor.id))
    before = (sorted(bound), site_of)
    for s in became_unbound:
        site_of = remove_site(sp, site_of, bound, s)
    for s in became_bound:
        site_of = add_site(sp, site_of, bound, s)
    if (sorted(bound), site_of) == before:
        return False
    st.voronoi = {"bound": sorted(bound), "site": site_of}
    st.coverage_version = (st.coverage_version or 0) + 1
    st.updated_at = utcnow()
    return True


def recompute_floor(session: Session, *, floor: FloorRow, bound: Iterable[str]) -> bool:
    """Full recompute (after an import or a reclassify); bumps the version on change."""
    st = _state(session, floor)
    sp = floor_spaces(session, floor_id=floor.id)
    b = sorted(set(bound) & set(sp.names))
    vor = {"bound": b, "site": full_voronoi(sp, b)}
    if st.voronoi == vor and st.coverage_version:
        return False
    st.voronoi = vor
    st.coverage_version = (st.coverage_version or 0) + 1
    st.updated_at = utcnow()
    return True


def coverage_document(
    session: Session, *, building: BuildingRow, floor: FloorRow
) -> dict[str, Any]:
    """``GET /v1/buildings/{b}/floors/{f}/coverage``: versioned Voronoi cells of a floor."""
    st = session.get(OrganicFloorStateRow, floor.id)
    sp = floor_spaces(session, floor_id=floor.id)
    vor = (st.voronoi if st else None) or {}
    bound = set(vor.get("bound", [])) & set(sp.names)
    site_of = vor.get("site") or {}
    if set(site_of) != set(sp.names):
        site_of = full_voronoi(sp, bound)
    n_all = len(sp.names)
    return {
        "building": building.name,
        "floor": floor.name,
        "version": st.coverage_version if st else 0,
        "plan_version": building.plan_version,
        "spaces": n_all,
        "bound": len(bound),
        "coverage": (len(bound) / n_all) if n_all else 0.0,
        "cells": cells(sp, site_of, bound),
        "unassigned": sorted(n for n in sp.names if site_of.get(n) is None),
        "site_of": {n: site_of.get(n) for n in sp.names},
    }
