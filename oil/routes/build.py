"""Route network generation (thesis §7.2): floor plan → :class:`RouteNetwork`.

Pipeline, per floor: per-space graphs (§7.2.1 steps 1-3, :mod:`~oil.routes.space_graph`),
portal nodes (step 4, :mod:`~oil.routes.portals`), merge of matching portal nodes of
adjacent spaces (§7.2.2, :mod:`~oil.routes.floor_merge`), links from portal nodes to at most
k interior nodes per side (step 5), removal of Inaccessible subgraphs and straight-line
refinement (§7.2.2); then, for the building, vertical edges (§7.2.3,
:mod:`~oil.routes.building_merge`). Horizontal portal pairs whose spaces lie on different
floor plans (half-stairs) are merged horizontally in a last building-level pass.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import shapely

from oil.floorplan.model import Building, Portal, PortalClass, Space, SpaceCategory
from oil.routes.building_merge import direction_of, vertical_edges, vertical_landings
from oil.routes.floor_merge import DETOUR, MATCH_TOLERANCE, merge_portal_nodes, straight_edges
from oil.routes.network import RouteNetwork
from oil.routes.portals import IMPLICIT_SPACING, PortalNodes, portal_nodes
from oil.routes.simplify import CONTOUR_THRESHOLD, DP_TOLERANCE, MERGE_THRESHOLD, buffered
from oil.routes.space_graph import (
    K_LINKS,
    interior_graphs,
    link_nodes,
    project_links,
    route_via_raw,
)


@dataclass(frozen=True, slots=True)
class RouteParams:
    """Tunables, defaulted to the thesis's values (§7.2.1; metres)."""

    contour_threshold: float = CONTOUR_THRESHOLD  # step 3a: 2 ft
    merge_threshold: float = MERGE_THRESHOLD  # step 3b: 3 ft (no thesis figure)
    dp_tolerance: float = DP_TOLERANCE  # step 3c: 1 ft (no thesis figure)
    implicit_spacing: float = IMPLICIT_SPACING  # step 4: 15 ft
    k_links: int = K_LINKS  # step 5: k = 2
    match_tolerance: float = MATCH_TOLERANCE  # §7.2.2: door nodes of a pair within 1 m
    detour: float = DETOUR  # §7.2.2 step 2
    simplify: bool = True
    refine: bool = True  # §7.2.2 step 2 (straight-line edges)
    #: step 5: "nearest" = the thesis (k nearest interior nodes); "project" (default, beyond
    #: the thesis) = the foot of the perpendicular on the nearest visible graph edge.
    link: str = "project"
    #: split contour edges longer than this before the CDT (None = the thesis: as drawn)
    densify: float | None = 2.0
    #: simplify contours by this tolerance (m) before the CDT (None = the thesis: as drawn)
    smooth: float | None = 0.3
    #: prune medial-axis spurs into convex corners (beyond the thesis)
    prune: bool = True
    inside_eps: float = 1e-3  # buffer for 'segment inside the space' tests

    def __post_init__(self) -> None:
        for f in (
            "contour_threshold",
            "merge_threshold",
            "dp_tolerance",
            "match_tolerance",
            "detour",
            "inside_eps",
        ):
            if getattr(self, f) < 0:
                raise ValueError(f"RouteParams.{f} must be >= 0")
        if self.implicit_spacing <= 0 or self.k_links < 1:
            raise ValueError("RouteParams: implicit_spacing must be > 0 and k_links >= 1")
        if self.link not in ("project", "nearest"):
            raise ValueError(f"RouteParams.link must be 'project' or 'nearest', not {self.link!r}")
        if self.densify is not None and self.densify <= 0:
            raise ValueError("RouteParams.densify must be > 0 or None")


class _Acc:
    """Growing node/edge tables during the build."""

    def __init__(self) -> None:
        self.xy: list[np.ndarray] = []
        self.owner: list[np.ndarray] = []
        self.kind: list[np.ndarray] = []
        self.pkind: list[np.ndarray] = []
        self.other: list[np.ndarray] = []
        self.n = 0
        self.edges: list[np.ndarray] = []
        self.role: list[np.ndarray] = []
        self.ekind: list[np.ndarray] = []

    def nodes(
        self,
        xy: np.ndarray,
        owner: np.ndarray,
        kind: str,
        pkind: np.ndarray | None = None,
        other: np.ndarray | None = None,
    ) -> np.ndarray:
        k = len(xy)
        self.xy.append(np.asarray(xy, float).reshape(-1, 2))
        self.owner.append(np.asarray(owner, int))
        self.kind.append(np.full(k, kind, dtype=object))
        self.pkind.append(np.full(k, "", dtype=object) if pkind is None else pkind.astype(object))
        self.other.append(np.full(k, -1) if other is None else np.asarray(other, int))
        ids = self.n + np.arange(k)
        self.n += k
        return ids

    def add_edges(self, e: np.ndarray, role: str, kind: str | np.ndarray = "horizontal") -> None:
        e = np.asarray(e, int).reshape(-1, 2)
        self.edges.append(e)
        self.role.append(np.full(len(e), role, dtype=object))
        self.ekind.append(
            np.full(len(e), kind, dtype=object)
            if isinstance(kind, str)
            else np.asarray(kind, dtype=object)
        )

    def cat(self, name: str) -> np.ndarray:
        parts = getattr(self, name)
        if not parts:
            return np.empty((0, 2)) if name == "xy" else np.empty(0, dtype=object)
        return np.concatenate(parts)


def _half_stairs(
    spaces: Sequence[Space], index: dict[str, int], portals: Sequence[Portal]
) -> np.ndarray:
    has_vertical = np.zeros(len(spaces), bool)
    for p in portals:
        if p.is_vertical:
            for n in (p.source, p.target):
                if n in index:
                    has_vertical[index[n]] = True
    vertical = np.array([s.category is SpaceCategory.VERTICAL for s in spaces], bool)
    return vertical & ~has_vertical


def _snap_inside(
    pts: np.ndarray, psp: np.ndarray, spaces: Sequence[Space], bpolys: np.ndarray
) -> np.ndarray:
    """Points outside their (buffered) space moved to the nearest point of the space."""
    if len(pts) == 0:
        return pts
    inside = shapely.covered_by(shapely.points(pts), bpolys[psp])
    out = np.flatnonzero(~inside)
    if len(out) == 0:
        return pts
    polys = np.array([spaces[i].polygon for i in psp[out]], dtype=object)
    has = np.array([g is not None for g in polys], bool)
    res = pts.copy()
    if has.any():
        o = out[has]
        line = shapely.shortest_line(polys[has], shapely.points(pts[o]))
        res[o] = shapely.get_coordinates(shapely.get_point(line, 0))
    return res


def _portal_pass(
    spaces: Sequence[Space], index: dict[str, int], portals: Sequence[Portal], p: RouteParams
) -> PortalNodes:
    """Step 4 and the §7.2.2 merge of matching portal nodes."""
    pn, positionless = portal_nodes(spaces, index, portals, spacing=p.implicit_spacing)
    return merge_portal_nodes(pn, spaces, index, positionless, match_tolerance=p.match_tolerance)


def _cat_pn(parts: list[PortalNodes]) -> PortalNodes:
    parts = [q for q in parts if len(q)]
    if not parts:
        return PortalNodes.empty()
    return PortalNodes(
        np.concatenate([q.xy for q in parts]),
        np.concatenate([q.source for q in parts]),
        np.concatenate([q.target for q in parts]),
        np.concatenate([q.kind for q in parts]),
    )


def build_route_network(
    building: Building,
    params: RouteParams | None = None,
    *,
    progress: Callable[[str], None] | None = None,
) -> RouteNetwork:
    """The route network of ``building`` (thesis §7.2), with per-floor timings in
    ``metadata['floor_timings']`` and step statistics in ``metadata['stats']``."""
    p = params or RouteParams()
    t_start = time.perf_counter()
    spaces: list[Space] = [s for f in building.floors for s in f.spaces]
    space_floor = np.array([i for i, f in enumerate(building.floors) for _ in f.spaces], int)
    index = {s.name: i for i, s in enumerate(spaces)}
    levels = np.array([f.level for f in building.floors], int)
    elev = np.array([f.elevation for f in building.floors], float)
    bpolys = buffered([s.polygon for s in spaces], p.inside_eps)
    all_portals = building.portals()
    half = _half_stairs(spaces, index, all_portals)
    stats: dict[str, dict[str, int]] = {}
    floor_t: dict[str, float] = {}
    # ---- per floor: per-space graphs (steps 1-3) and portal nodes (step 4, merge) ------------
    gx, go, ge, pns = [], [], [], []
    rawx, rawo, rawe = [], [], []
    offset = n_int = n_raw = 0
    for fi, fl in enumerate(building.floors):
        t0 = time.perf_counter()
        (xy, own, e), st, (rx, ro, re_) = interior_graphs(
            fl.spaces,
            contour_threshold=p.contour_threshold,
            merge_threshold=p.merge_threshold,
            dp_tolerance=p.dp_tolerance,
            simplify=p.simplify,
            densify=p.densify,
            smooth=p.smooth,
            prune=p.prune,
            return_raw=True,
            bpolys=bpolys[offset : offset + len(fl.spaces)],
        )
        rawx.append(rx)
        rawo.append(ro + offset)
        rawe.append(re_ + n_raw)
        n_raw += len(rx)
        gx.append(xy)
        go.append(own + offset)
        ge.append(e + n_int)
        n_int += len(xy)
        offset += len(fl.spaces)
        same = [
            q
            for q in fl.portals
            if q.portal_class is PortalClass.HORIZONTAL
            and q.source in index
            and q.target in index
            and space_floor[index[q.source]] == space_floor[index[q.target]] == fi
        ]
        pns.append(_portal_pass(spaces, index, same, p))
        floor_t[fl.name] = time.perf_counter() - t0
        stats[fl.name] = {**st, "portal_nodes": len(pns[-1])}
        if progress:
            progress(fl.name)
    t0 = time.perf_counter()
    cross = [
        q
        for q in all_portals
        if q.portal_class is PortalClass.HORIZONTAL
        and q.source in index
        and q.target in index
        and space_floor[index[q.source]] != space_floor[index[q.target]]
    ]
    if cross:  # half-stairs whose partner lies in another floor plan: merged horizontally
        pns.append(_portal_pass(spaces, index, cross, p))
    pn = _cat_pn(pns)
    ixy = np.concatenate(gx) if gx else np.empty((0, 2))
    iown = np.concatenate(go).astype(int) if go else np.empty(0, int)
    iedges = np.concatenate(ge).astype(int).reshape(-1, 2) if ge else np.empty((0, 2), int)
    vxy, vspace, vkind, vpairs = vertical_landings(spaces, index, all_portals)
    # ---- step 5: links from portal nodes (both sides) and landings ----------------------
    pts = np.concatenate([pn.xy, pn.xy, vxy])
    psp = np.r_[pn.source, pn.target, vspace].astype(int)
    P = len(pn)
    # a portal node drawn in a gap between two spaces (e.g. a mall unit's contour a few dm
    # off the walkable area) is tested for visibility from its nearest point in the space
    pts = _snap_inside(pts, psp, spaces, bpolys)
    if p.link == "project":
        (ixy, iown, iedges), lk, unresolved = project_links(
            pts, psp, ixy, iown, iedges, bpolys, snap=max(p.merge_threshold, 1e-6)
        )
    else:
        lk, unresolved = np.empty((0, 2), int), np.arange(len(pts))
    links_blind = 0
    if len(unresolved):
        pairs, vis = link_nodes(pts[unresolved], psp[unresolved], ixy, iown, bpolys, k=p.k_links)
        blind = np.unique(pairs[~vis, 0])
        keep = ~np.isin(pairs[:, 0], blind)
        lk = np.concatenate([lk, np.column_stack([unresolved[pairs[keep, 0]], pairs[keep, 1]])])
        if len(blind):  # no visible node: walk the raw medial axis (space_graph.route_via_raw)
            raw = (
                np.concatenate(rawx),
                np.concatenate(rawo).astype(int),
                np.concatenate(rawe).astype(int).reshape(-1, 2),
            )
            req = unresolved[blind]
            (ixy, iown, iedges), lk2, left = route_via_raw(
                pts[req], psp[req], (ixy, iown, iedges), raw, bpolys
            )
            lk = np.concatenate([lk, np.column_stack([req[lk2[:, 0]], lk2[:, 1]])])
            if len(left):  # nothing visible at all: the nearest node, counted
                pairs, _ = link_nodes(pts[req[left]], psp[req[left]], ixy, iown, bpolys, k=1)
                lk = np.concatenate([lk, np.column_stack([req[left][pairs[:, 0]], pairs[:, 1]])])
                links_blind = len(left)
    # global node ids: interior, portal, vertical
    n_i = len(ixy)
    req_node = np.r_[n_i + np.arange(P), n_i + np.arange(P), n_i + P + np.arange(len(vxy))]
    L = np.column_stack([req_node[lk[:, 0]], lk[:, 1]]) if len(lk) else np.empty((0, 2), int)
    LS = iown[lk[:, 1]] if len(lk) else np.empty(0, int)
    xy = np.concatenate([ixy, pn.xy, vxy])
    owner = np.r_[iown, pn.source, vspace].astype(int)
    kind = np.r_[
        np.full(n_i, "interior", dtype=object),
        np.full(P, "portal", dtype=object),
        np.full(len(vxy), "vertical", dtype=object),
    ]
    pkind = np.r_[np.full(n_i, "", dtype=object), pn.kind.astype(object), vkind.astype(object)]
    other = np.r_[np.full(n_i, -1), pn.target, np.full(len(vxy), -1)].astype(int)
    E = np.concatenate([iedges, L])
    role = np.r_[
        np.full(len(iedges), "intra", dtype=object), np.full(len(L), "portal_link", dtype=object)
    ]
    half_e = half[owner[E[:, 0]]] & half[owner[E[:, 1]]] if len(E) else np.zeros(0, bool)
    half_e |= np.r_[np.zeros(len(iedges), bool), half[LS]] if len(E) else half_e
    ekind = np.where(half_e, "dual", "horizontal").astype(object)
    # ---- remove Inaccessible subgraphs (§7.2.2 step 1) ------------------------------------
    inacc = np.array([not s.category.accessible for s in spaces], bool)
    drop = inacc[owner] | ((other >= 0) & inacc[np.maximum(other, 0)])
    keep_edge = ~drop[E].any(1) if len(E) else np.zeros(0, bool)
    # ---- straight-line refinement across adjacent spaces (§7.2.2 step 2) ------------------
    portal_mask = kind == "portal"
    if p.refine and len(L):
        # only across implicit portals: a straight line through a door's wall is not a path
        ok = ~drop[L].any(1) & portal_mask[L[:, 0]] & (pkind[L[:, 0]] == "implicit")
        se = straight_edges(
            xy, L[ok], LS[ok], bpolys, detour=p.detour, max_offset=p.implicit_spacing / 2
        )
        if len(se):
            E = np.concatenate([E, se])
            role = np.r_[role, np.full(len(se), "merge", dtype=object)]
            hk = np.where(half[owner[se[:, 0]]] | half[owner[se[:, 1]]], "dual", "horizontal")
            ekind = np.r_[ekind, hk.astype(object)]
            keep_edge = np.r_[keep_edge, np.ones(len(se), bool)]
    # ---- vertical edges (§7.2.3) --------------------------------------------------------------
    vids = n_i + P + np.arange(len(vxy))
    VE, vk = vertical_edges(vspace, vkind, vpairs, levels[space_floor])
    if len(VE):
        E = np.concatenate([E, vids[VE]])
        role = np.r_[role, np.full(len(VE), "vertical", dtype=object)]
        ekind = np.r_[ekind, vk]
        keep_edge = np.r_[keep_edge, ~drop[vids[VE]].any(1)]
    E, role, ekind = E[keep_edge], role[keep_edge], ekind[keep_edge]
    new = np.full(len(xy), -1)
    new[~drop] = np.arange((~drop).sum())
    E = new[E].reshape(-1, 2)
    xy, owner, kind, pkind, other = xy[~drop], owner[~drop], kind[~drop], pkind[~drop], other[~drop]
    # an interior node on top of a portal/landing node (e.g. the centre of a one-node space
    # holding a lift landing) is merged into it: no zero-length edges
    if len(E):
        d = np.linalg.norm(xy[E[:, 0]] - xy[E[:, 1]], axis=1)
        z = d < 1e-6
        ia, ib = kind[E[:, 0]] == "interior", kind[E[:, 1]] == "interior"
        src = np.where(ia, E[:, 0], E[:, 1])[z & (ia ^ ib)]
        dst = np.where(ia, E[:, 1], E[:, 0])[z & (ia ^ ib)]
        if len(src):
            _, first_src = np.unique(src, return_index=True)
            target = np.arange(len(xy))
            target[src[first_src]] = dst[first_src]
            E = target[E]
            keep_n = np.ones(len(xy), bool)
            keep_n[src[first_src]] = False
            new = np.full(len(xy), -1)
            new[keep_n] = np.arange(keep_n.sum())
            E = new[E]
            xy, owner, kind = xy[keep_n], owner[keep_n], kind[keep_n]
            pkind, other = pkind[keep_n], other[keep_n]
    # canonical edge order, no duplicates (the first role of a duplicate pair is kept)
    if len(E):
        Es = np.sort(E, axis=1)
        ok = Es[:, 0] != Es[:, 1]
        E, Es, role, ekind = E[ok], Es[ok], role[ok], ekind[ok]
        _, first = np.unique(Es, axis=0, return_index=True)
        first = np.sort(first)
        vert = role[first] == "vertical"
        E = np.where(vert[:, None], E[first], Es[first])
        role, ekind = role[first], ekind[first]
    fl_of = space_floor[owner]
    lv = levels[fl_of]
    if len(E):
        dz = elev[fl_of[E[:, 1]]] - elev[fl_of[E[:, 0]]]
        length = np.hypot(np.linalg.norm(xy[E[:, 1]] - xy[E[:, 0]], axis=1), dz)
        fdiff = lv[E[:, 1]] - lv[E[:, 0]]
    else:
        length, fdiff = np.empty(0), np.empty(0, int)
    direction = np.where(role == "vertical", direction_of(fdiff), "").astype(object)
    floor_names = np.array([f.name for f in building.floors], dtype=object)
    stype = np.array([s.type_code for s in spaces], dtype=object)
    scat = np.array([s.category.value for s in spaces], dtype=object)
    sname = np.array([s.name for s in spaces], dtype=object)
    pclass = np.where(kind == "portal", "horizontal", np.where(kind == "vertical", "vertical", ""))
    merge_s = time.perf_counter() - t0
    total = time.perf_counter() - t_start
    return RouteNetwork(
        xy=xy,
        floor=floor_names[fl_of],
        level=lv.astype(int),
        space=sname[owner],
        space_type=stype[owner],
        category=scat[owner],
        kind=kind.astype(object),
        portal_class=pclass.astype(object),
        portal_kind=pkind.astype(object),
        door=(pkind == "explicit").astype(bool),
        other_space=np.where(other >= 0, sname[np.maximum(other, 0)], "").astype(object),
        edges=E.astype(int).reshape(-1, 2),
        length=length.astype(float),
        edge_kind=ekind.astype(object),
        role=role.astype(object),
        direction=direction,
        floor_diff=fdiff.astype(int),
        metadata={
            "building": building.name,
            "build_s": total,
            "link_merge_s": merge_s,
            "links_without_visibility": links_blind,
            "floor_timings": floor_t,
            "stats": stats,
        },
    )
