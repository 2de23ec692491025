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
from typing import cast

import numpy as np
import shapely

from oil.floorplan.model import Building, Portal, PortalClass, Space, SpaceCategory
from oil.routes.building_merge import direction_of, vertical_edges, vertical_landings
from oil.routes.floor_merge import DETOUR, MATCH_TOLERANCE, merge_portal_nodes, straight_edges
from oil.routes.network import RouteNetwork
from oil.routes.portals import IMPLICIT_SPACING, PortalNodes, portal_nodes
from oil.routes.simplify import (
    CONTOUR_THRESHOLD,
    DP_TOLERANCE,
    MERGE_THRESHOLD,
    Graph,
    buffered,
)
from oil.routes.space_graph import (
    K_LINKS,
    interior_graphs,
    link_nodes,
    project_links,
    route_via_raw,
)


@dataclass(frozen=True, slots=True)
class RouteParams:
    """Tunables, defaulted to the thesis's values (§7.2.1; metres).

    Parameters
    ----------
    contour_threshold, merge_threshold, dp_tolerance : float
        Step 3a, 3b and 3c: 2, 3 and 1 ft.
    implicit_spacing : float
        Step 4: one implicit-portal node per 15 ft of traversable boundary.
    k_links : int
        Step 5: links per portal node (2).
    match_tolerance, detour : float
        §7.2.2: door nodes of a pair within 1 m are one; a straight edge is added above a
        5 % detour.
    simplify, refine : bool
        Run step 3; add §7.2.2 step 2's straight edges.
    link : {"project", "nearest"}
        Step 5: ``"nearest"`` is the thesis's k nearest interior nodes; ``"project"``
        (default, beyond the thesis) the foot of the perpendicular on the nearest
        visible graph edge.
    densify, smooth : float or None
        Split contour edges longer than this / simplify contours by this before the CDT
        (None: the thesis, as drawn).
    prune : bool
        Prune medial-axis spurs into convex corners (beyond the thesis).
    inside_eps : float
        Buffer of the "segment inside the space" tests.

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> thesis = RouteParams(link="nearest", densify=None, smooth=None, prune=False)
    >>> build_route_network(Building.example(), thesis).n_nodes
    6
    >>> RouteParams(k_links=0)
    Traceback (most recent call last):
    ...
    ValueError: RouteParams: implicit_spacing must be > 0 and k_links >= 1
    """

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


@dataclass(frozen=True, slots=True)
class _Spaces:
    """The building's spaces in one index (floor by floor) and what each step reads of them."""

    spaces: list[Space]
    floor: np.ndarray  # floor index of each space
    index: dict[str, int]
    levels: np.ndarray  # per floor
    elevation: np.ndarray  # per floor
    bpolys: np.ndarray  # buffered polygons, for 'inside the space' tests
    portals: list[Portal]
    half: np.ndarray  # half-stair spaces (dual edges)

    @classmethod
    def of(cls, building: Building, p: RouteParams) -> _Spaces:
        spaces = [s for f in building.floors for s in f.spaces]
        index = {s.name: i for i, s in enumerate(spaces)}
        portals = list(building.portals())
        return cls(
            spaces=spaces,
            floor=np.array([i for i, f in enumerate(building.floors) for _ in f.spaces], int),
            index=index,
            levels=np.array([f.level for f in building.floors], int),
            elevation=np.array([f.elevation for f in building.floors], float),
            bpolys=buffered([s.polygon for s in spaces], p.inside_eps),
            portals=portals,
            half=_half_stairs(spaces, index, portals),
        )

    def horizontal(self, portals: Sequence[Portal], *, same_floor: int | None) -> list[Portal]:
        """Horizontal portals between known spaces: on floor ``same_floor``, or (None) the
        ones whose two spaces lie on different floors."""
        out = []
        for q in portals:
            if q.portal_class is not PortalClass.HORIZONTAL:
                continue
            if q.source not in self.index or q.target not in self.index:
                continue
            fs, ft = self.floor[self.index[q.source]], self.floor[self.index[q.target]]
            if (fs == ft == same_floor) if same_floor is not None else fs != ft:
                out.append(q)
        return out


@dataclass(slots=True)
class _FloorGraphs:
    """Per-space graphs of every floor (steps 1-3) and portal nodes (step 4), concatenated."""

    interior: Graph
    raw: Graph  # the unsimplified medial axis, for links that see no simplified node
    portals: PortalNodes
    stats: dict[str, dict[str, int]]
    timings: dict[str, float]


def _cat_graphs(parts: list[Graph]) -> Graph:
    """One graph of per-floor graphs whose owners and edges are already offset."""
    if not parts:
        return np.empty((0, 2)), np.empty(0, int), np.empty((0, 2), int)
    return (
        np.concatenate([g[0] for g in parts]),
        np.concatenate([g[1] for g in parts]).astype(int),
        np.concatenate([g[2] for g in parts]).astype(int).reshape(-1, 2),
    )


def _floor_graphs(
    building: Building,
    sp: _Spaces,
    p: RouteParams,
    progress: Callable[[str], object] | None,
) -> _FloorGraphs:
    """Steps 1-4 and the §7.2.2 portal-node merge, floor by floor; then half-stairs whose
    partner lies in another floor plan, merged horizontally."""
    interior: list[Graph] = []
    raw: list[Graph] = []
    pns: list[PortalNodes] = []
    stats: dict[str, dict[str, int]] = {}
    timings: dict[str, float] = {}
    offset = n_int = n_raw = 0
    for fi, fl in enumerate(building.floors):
        t0 = time.perf_counter()
        res = interior_graphs(
            fl.spaces,
            contour_threshold=p.contour_threshold,
            merge_threshold=p.merge_threshold,
            dp_tolerance=p.dp_tolerance,
            simplify=p.simplify,
            densify=p.densify,
            smooth=p.smooth,
            prune=p.prune,
            return_raw=True,
            bpolys=sp.bpolys[offset : offset + len(fl.spaces)],
        )
        (xy, own, e), st, (rx, ro, re_) = cast(tuple[Graph, dict[str, int], Graph], res)
        raw.append((rx, ro + offset, re_ + n_raw))
        interior.append((xy, own + offset, e + n_int))
        n_raw += len(rx)
        n_int += len(xy)
        offset += len(fl.spaces)
        pns.append(_portal_pass(sp.spaces, sp.index, sp.horizontal(fl.portals, same_floor=fi), p))
        timings[fl.name] = time.perf_counter() - t0
        stats[fl.name] = {**st, "portal_nodes": len(pns[-1])}
        if progress:
            progress(fl.name)
    cross = sp.horizontal(sp.portals, same_floor=None)
    if cross:
        pns.append(_portal_pass(sp.spaces, sp.index, cross, p))
    return _FloorGraphs(_cat_graphs(interior), _cat_graphs(raw), _cat_pn(pns), stats, timings)


def _link_requests(
    pts: np.ndarray, psp: np.ndarray, fg: _FloorGraphs, sp: _Spaces, p: RouteParams
) -> tuple[Graph, np.ndarray, int]:
    """Step 5: link each portal-node side and landing (``pts``, in space ``psp``) to the
    interior graph. Returns the interior graph (projection may split its edges), the links
    (request index, interior node) and how many requests saw no node at all."""
    graph = fg.interior
    if p.link == "project":
        graph, lk, unresolved = project_links(
            pts, psp, *graph, sp.bpolys, snap=max(p.merge_threshold, 1e-6)
        )
    else:
        lk, unresolved = np.empty((0, 2), int), np.arange(len(pts))
    if not len(unresolved):
        return graph, lk, 0
    ixy, iown, _ = graph
    pairs, vis = link_nodes(pts[unresolved], psp[unresolved], ixy, iown, sp.bpolys, k=p.k_links)
    blind = np.unique(pairs[~vis, 0])
    keep = ~np.isin(pairs[:, 0], blind)
    lk = np.concatenate([lk, np.column_stack([unresolved[pairs[keep, 0]], pairs[keep, 1]])])
    if not len(blind):
        return graph, lk, 0
    # no visible node: walk the raw medial axis (space_graph.route_via_raw)
    req = unresolved[blind]
    graph, lk2, left = route_via_raw(pts[req], psp[req], graph, fg.raw, sp.bpolys)
    lk = np.concatenate([lk, np.column_stack([req[lk2[:, 0]], lk2[:, 1]])])
    if not len(left):
        return graph, lk, 0
    # nothing visible at all: the nearest node, counted
    ixy, iown, _ = graph
    pairs, _ = link_nodes(pts[req[left]], psp[req[left]], ixy, iown, sp.bpolys, k=1)
    lk = np.concatenate([lk, np.column_stack([req[left][pairs[:, 0]], pairs[:, 1]])])
    return graph, lk, len(left)


@dataclass(slots=True)
class _Net:
    """Node and edge tables of the network under construction (global node ids)."""

    xy: np.ndarray
    owner: np.ndarray  # space index
    kind: np.ndarray  # interior / portal / vertical
    pkind: np.ndarray  # portal kind of portal nodes ("" otherwise)
    other: np.ndarray  # the space on the other side of a portal node (-1 otherwise)
    edges: np.ndarray
    role: np.ndarray  # intra / portal_link / merge / vertical
    ekind: np.ndarray  # horizontal / dual / vertical kinds
    keep_edge: np.ndarray

    def add_edges(self, e: np.ndarray, role: str, ekind: np.ndarray, keep: np.ndarray) -> None:
        self.edges = np.concatenate([self.edges, e])
        self.role = np.r_[self.role, np.full(len(e), role, dtype=object)]
        self.ekind = np.r_[self.ekind, ekind]
        self.keep_edge = np.r_[self.keep_edge, keep]

    def keep_nodes(self, keep: np.ndarray) -> None:
        """Drop the nodes not in ``keep`` (edges must not touch them) and renumber."""
        new = np.full(len(self.xy), -1)
        new[keep] = np.arange(keep.sum())
        self.edges = new[self.edges].reshape(-1, 2)
        self.xy, self.owner, self.kind = self.xy[keep], self.owner[keep], self.kind[keep]
        self.pkind, self.other = self.pkind[keep], self.other[keep]


def _assemble(
    graph: Graph,
    pn: PortalNodes,
    landings: tuple[np.ndarray, np.ndarray, np.ndarray],
    links: np.ndarray,
    half: np.ndarray,
) -> tuple[_Net, np.ndarray, np.ndarray]:
    """Global node ids (interior, portal, vertical) and the intra and portal-link edges.
    Also returns the portal links (global ids) and the space of their interior end."""
    ixy, iown, iedges = graph
    vxy, vspace, vkind = landings
    n_i, P, V = len(ixy), len(pn), len(vxy)
    req_node = np.r_[n_i + np.arange(P), n_i + np.arange(P), n_i + P + np.arange(V)]
    L = (
        np.column_stack([req_node[links[:, 0]], links[:, 1]])
        if len(links)
        else np.empty((0, 2), int)
    )
    LS = iown[links[:, 1]] if len(links) else np.empty(0, int)
    owner = np.r_[iown, pn.source, vspace].astype(int)
    E = np.concatenate([iedges, L])
    half_e = half[owner[E[:, 0]]] & half[owner[E[:, 1]]] if len(E) else np.zeros(0, bool)
    half_e |= np.r_[np.zeros(len(iedges), bool), half[LS]] if len(E) else half_e
    net = _Net(
        xy=np.concatenate([ixy, pn.xy, vxy]),
        owner=owner,
        kind=np.r_[
            np.full(n_i, "interior", dtype=object),
            np.full(P, "portal", dtype=object),
            np.full(V, "vertical", dtype=object),
        ],
        pkind=np.r_[np.full(n_i, "", dtype=object), pn.kind.astype(object), vkind.astype(object)],
        other=np.r_[np.full(n_i, -1), pn.target, np.full(V, -1)].astype(int),
        edges=E,
        role=np.r_[
            np.full(len(iedges), "intra", dtype=object),
            np.full(len(L), "portal_link", dtype=object),
        ],
        ekind=np.where(half_e, "dual", "horizontal").astype(object),
        keep_edge=np.zeros(len(E), bool),
    )
    return net, L, LS


def _refine(
    net: _Net, L: np.ndarray, LS: np.ndarray, drop: np.ndarray, sp: _Spaces, p: RouteParams
) -> None:
    """§7.2.2 step 2: straight-line edges across adjacent spaces, only across implicit
    portals (a straight line through a door's wall is not a path)."""
    if not (p.refine and len(L)):
        return
    portal = net.kind == "portal"
    ok = ~drop[L].any(1) & portal[L[:, 0]] & (net.pkind[L[:, 0]] == "implicit")
    se = straight_edges(
        net.xy, L[ok], LS[ok], sp.bpolys, detour=p.detour, max_offset=p.implicit_spacing / 2
    )
    if len(se):
        hk = np.where(
            sp.half[net.owner[se[:, 0]]] | sp.half[net.owner[se[:, 1]]], "dual", "horizontal"
        )
        net.add_edges(se, "merge", hk.astype(object), np.ones(len(se), bool))


def _merge_coincident(net: _Net) -> None:
    """An interior node on top of a portal/landing node (e.g. the centre of a one-node space
    holding a lift landing) is merged into it: no zero-length edges."""
    E = net.edges
    if not len(E):
        return
    z = np.linalg.norm(net.xy[E[:, 0]] - net.xy[E[:, 1]], axis=1) < 1e-6
    ia, ib = net.kind[E[:, 0]] == "interior", net.kind[E[:, 1]] == "interior"
    src = np.where(ia, E[:, 0], E[:, 1])[z & (ia ^ ib)]
    dst = np.where(ia, E[:, 1], E[:, 0])[z & (ia ^ ib)]
    if not len(src):
        return
    _, first_src = np.unique(src, return_index=True)
    target = np.arange(len(net.xy))
    target[src[first_src]] = dst[first_src]
    net.edges = target[E]
    keep = np.ones(len(net.xy), bool)
    keep[src[first_src]] = False
    net.keep_nodes(keep)


def _canonical_edges(net: _Net) -> None:
    """Canonical edge order, no loops, no duplicates (the first role of a duplicate pair is
    kept); vertical edges keep their direction."""
    if not len(net.edges):
        return
    Es = np.sort(net.edges, axis=1)
    ok = Es[:, 0] != Es[:, 1]
    E, Es, role, ekind = net.edges[ok], Es[ok], net.role[ok], net.ekind[ok]
    _, first = np.unique(Es, axis=0, return_index=True)
    first = np.sort(first)
    vert = role[first] == "vertical"
    net.edges = np.where(vert[:, None], E[first], Es[first])
    net.role, net.ekind = role[first], ekind[first]


def _route_network(
    net: _Net, building: Building, sp: _Spaces, metadata: dict[str, object]
) -> RouteNetwork:
    """The :class:`RouteNetwork` of the finished tables: lengths (3-D across floors),
    floor differences and directions of vertical edges, space attributes per node."""
    E, xy, owner, kind, pkind, other = net.edges, net.xy, net.owner, net.kind, net.pkind, net.other
    fl_of = sp.floor[owner]
    lv = sp.levels[fl_of]
    if len(E):
        dz = sp.elevation[fl_of[E[:, 1]]] - sp.elevation[fl_of[E[:, 0]]]
        length = np.hypot(np.linalg.norm(xy[E[:, 1]] - xy[E[:, 0]], axis=1), dz)
        fdiff = lv[E[:, 1]] - lv[E[:, 0]]
    else:
        length, fdiff = np.empty(0), np.empty(0, int)
    floor_names = np.array([f.name for f in building.floors], dtype=object)
    stype = np.array([s.type_code for s in sp.spaces], dtype=object)
    scat = np.array([s.category.value for s in sp.spaces], dtype=object)
    sname = np.array([s.name for s in sp.spaces], dtype=object)
    pclass = np.where(kind == "portal", "horizontal", np.where(kind == "vertical", "vertical", ""))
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
        edge_kind=net.ekind.astype(object),
        role=net.role.astype(object),
        direction=np.where(net.role == "vertical", direction_of(fdiff), "").astype(object),
        floor_diff=fdiff.astype(int),
        metadata=metadata,
    )


def build_route_network(
    building: Building,
    params: RouteParams | None = None,
    *,
    progress: Callable[[str], object] | None = None,
) -> RouteNetwork:
    """The route network of ``building`` (thesis §7.2), with per-floor timings in
    ``metadata['floor_timings']`` and step statistics in ``metadata['stats']``.

    Parameters
    ----------
    building : Building
        A validated floor plan (:func:`oil.floorplan.io.load_floorplan`).
    params : RouteParams, optional
        Thresholds of the graph steps; default the thesis's.
    progress : callable, optional
        Called with a short message as each floor is done.

    Returns
    -------
    RouteNetwork

    Examples
    --------
    A generated two-floor office: each floor's network is one piece, joined by stairs and
    a lift, and every accessible space is reachable:

    >>> from oil.sim.building import generate_office_building
    >>> b = generate_office_building(seed=0, floors=2, rooms_per_side=2)
    >>> net = build_route_network(b)
    >>> net.components_per_floor()
    {'F1': 1, 'F2': 1}
    >>> sorted(set(net.edge_kind.tolist()))
    ['elevator', 'horizontal', 'stair']
    >>> rooms = [s.name for f in b.floors for s in f.spaces if s.category.accessible]
    >>> net.unreachable_spaces(rooms)
    []
    """
    p = params or RouteParams()
    t_start = time.perf_counter()
    sp = _Spaces.of(building, p)
    fg = _floor_graphs(building, sp, p, progress)
    t0 = time.perf_counter()
    pn = fg.portals
    vxy, vspace, vkind, vpairs = vertical_landings(sp.spaces, sp.index, sp.portals)
    # step 5: links from portal nodes (both sides) and landings. A portal node drawn in a
    # gap between two spaces (e.g. a mall unit's contour a few dm off the walkable area) is
    # tested for visibility from its nearest point in the space.
    psp = np.r_[pn.source, pn.target, vspace].astype(int)
    pts = _snap_inside(np.concatenate([pn.xy, pn.xy, vxy]), psp, sp.spaces, sp.bpolys)
    graph, links, links_blind = _link_requests(pts, psp, fg, sp, p)
    net, L, LS = _assemble(graph, pn, (vxy, vspace, vkind), links, sp.half)
    # remove Inaccessible subgraphs (§7.2.2 step 1)
    inacc = np.array([not s.category.accessible for s in sp.spaces], bool)
    drop = inacc[net.owner] | ((net.other >= 0) & inacc[np.maximum(net.other, 0)])
    net.keep_edge = ~drop[net.edges].any(1) if len(net.edges) else np.zeros(0, bool)
    _refine(net, L, LS, drop, sp, p)
    # vertical edges (§7.2.3)
    vids = len(graph[0]) + len(pn) + np.arange(len(vxy))
    VE, vk = vertical_edges(vspace, vkind, vpairs, sp.levels[sp.floor])
    if len(VE):
        net.add_edges(vids[VE], "vertical", vk, ~drop[vids[VE]].any(1))
    keep = net.keep_edge
    net.edges, net.role, net.ekind = net.edges[keep], net.role[keep], net.ekind[keep]
    net.keep_nodes(~drop)
    _merge_coincident(net)
    _canonical_edges(net)
    merge_s = time.perf_counter() - t0
    metadata: dict[str, object] = {
        "building": building.name,
        "build_s": time.perf_counter() - t_start,
        "link_merge_s": merge_s,
        "links_without_visibility": links_blind,
        "floor_timings": fg.timings,
        "stats": fg.stats,
    }
    return _route_network(net, building, sp, metadata)
