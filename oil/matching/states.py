"""The matcher's state graph over a route network (thesis §8.2.3).

States represent location and heading at the end of a unit motion:

- *node-states*: eight per route-network node, one per heading quantised to pi/4 (the
  heading a user has after turning on the spot there); index ``8 * node + h``;
- *edge-states*: two per route edge (one per direction), for local edges, vertical
  connections (stairs, lifts, half-stair ``dual`` edges) and *express* edges: chains of
  horizontal edges that are together nearly straight, found by breadth-first search from
  each node with the Douglas-Peucker criterion (every inner node within ``tolerance`` of
  the chord, in order along it), and stairwell transits over several flights (one stair
  motion summarises a whole transit, §8.2.5); index ``8 * n_nodes + e``.

Each state carries what the models need (length, heading, floor, space, category, door,
vertical kind and direction, floor difference) and the one-action reachability of §8.2.4:
node-state on A -> node-states on A and edge-states leaving A; edge-state A->B ->
node-states on B (and, with ``StateParams.continuation``, edge-states leaving B other than
B->A: monotonicity, §8.1). Each move has its expected turn angle.

The graph is built once per route-network version (:func:`network_key`), saved as one
``.npz`` (:meth:`StateGraph.save` / :meth:`StateGraph.load`) and cached by key
(:func:`cached_state_graph`).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import uuid
import zipfile
from collections import deque
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from oil.routes.network import RouteNetwork

__all__ = [
    "N_HEADINGS",
    "StateGraph",
    "StateParams",
    "build_state_graph",
    "cached_state_graph",
    "express_edges",
    "stair_chains",
    "network_key",
]

log = logging.getLogger(__name__)

N_HEADINGS = 8  # §8.2.3: eight relative headings per node
FORMAT_VERSION = 4
VERTICAL_KINDS = ("stair", "elevator", "dual")


@dataclass(frozen=True)
class StateParams:
    """State-model parameters (§8.2.3).

    Parameters
    ----------
    tolerance_m : float, default 2.0
        Douglas-Peucker criterion for express edges: the largest distance of an inner node
        from the chord. The thesis gives no figure; its model (:meth:`thesis`) keeps
        express edges straight within 1 m (about half a corridor's width). The default,
        2 m, also lets them pass through bends (a walk through a weak turn the labeller
        missed), whose inner turns ``MatchConfig.bend_sigma`` scores (docs/matching.md,
        "Bends").
    express_max_m : float, default 30.0
        Longest express edge; longer straight walks are split at 15 s (§8.2.6, about 20 m).
    landing_reach_m : float, default 3.0
        Stairs and lifts are also reachable from (and lead to) the node-states of nodes one
        horizontal edge of at most this length from their landing: the short walk between a
        stairwell's door and its landing is often not detected as a motion of its own.
    continuation : bool, default False
        Also store edge-state A->B -> edge-states leaving B (consecutive walks without a
        node-state between). Off, the thesis's moves only; the tracker then passes two
        consecutive edge motions through a node-state at their junction (a zero-length
        stationary step), which needs far fewer moves in long corridors (k nodes in a line
        have ~k^2 express edges, and continuations would pair them all).

    Examples
    --------
    >>> StateParams(express_max_m=20.0).tolerance_m, StateParams.thesis().tolerance_m
    (2.0, 1.0)
    >>> StateParams(express_max_m=0.0)
    Traceback (most recent call last):
    ...
    ValueError: tolerance_m must be >= 0 and express_max_m > 0
    """

    tolerance_m: float = 2.0
    express_max_m: float = 30.0
    continuation: bool = False
    landing_reach_m: float = 3.0

    def __post_init__(self) -> None:
        if self.tolerance_m < 0 or self.express_max_m <= 0:
            raise ValueError("tolerance_m must be >= 0 and express_max_m > 0")

    @classmethod
    def thesis(cls) -> StateParams:
        """The thesis's state model (§8.2.3): express edges straight within 1 m.

        Returns
        -------
        StateParams
            The defaults with ``tolerance_m`` 1.0 (pair it with ``MatchConfig.thesis()``).

        Examples
        --------
        >>> StateParams.thesis() == StateParams(tolerance_m=1.0)
        True
        """
        return cls(tolerance_m=1.0)


@dataclass(frozen=True, eq=False)
class StateGraph:
    """Node- and edge-states with their properties and the one-action moves (see module).

    Built by :func:`build_state_graph`; the per-state arrays have one entry per state S
    (node-states first, eight headings per route node, then edge-states).

    Parameters
    ----------
    n_nodes : int
        Route nodes.
    is_edge, node, heading_q : array (S,)
        Edge-state or not; a node-state's node and heading sector 0..7 (-1 for edges).
    src_node, dst_node : array (S,)
        An edge-state's start and end node (a node-state's own node).
    heading, length : array (S,)
        Direction (rad, map frame, x east = 0, counter-clockwise; nan: vertical) and
        length (m, 0 for node-states).
    level, floor, space, category : array (S,)
        Level, floor name, parent space and its category at the state's end.
    door : array (S,) of bool
        A node-state on a door node.
    vkind, floor_diff, express, spiral : array (S,)
        Vertical kind (``''``, stair, elevator, dual), signed level change, express edge,
        and spiral sense (+1 counter-clockwise, -1 clockwise, 0 straight or unknown).
    path_ptr, path_nodes : array
        The nodes of edge-state e are ``path_nodes[path_ptr[e]:path_ptr[e + 1]]``.
    node_xy, node_level, node_floor, node_space : array (n_nodes, ...)
        Route node positions and attributes (for trajectories).
    move_src, move_dst, move_psi : array (M,)
        The moves: source and destination state, expected turn angle (nan: none).
    key : str
        The :func:`network_key` the graph was built for.

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> from oil.routes.build import build_route_network
    >>> g = build_state_graph(build_route_network(Building.example()))
    >>> bool((~g.is_edge[: 8 * g.n_nodes]).all()), g.heading_q[:8].tolist()
    (True, [0, 1, 2, 3, 4, 5, 6, 7])
    >>> bool((g.length[g.is_edge] > 0).all()), len(g.move_src) == len(g.move_dst)
    (True, True)
    """

    n_nodes: int
    # per state (S,)
    is_edge: np.ndarray  # bool
    node: np.ndarray  # node of a node-state, -1 for edge-states
    heading_q: np.ndarray  # 0..7 for node-states, -1 for edge-states
    src_node: np.ndarray  # edge-states: start node; node-states: the node
    dst_node: np.ndarray  # edge-states: end node; node-states: the node
    heading: np.ndarray  # rad (map frame, x east = 0, counter-clockwise); nan: vertical
    length: np.ndarray  # m (0 for node-states)
    level: np.ndarray  # level at the end of the state (dst node)
    floor: np.ndarray  # floor name at the end (str)
    space: np.ndarray  # parent space at the end (str)
    category: np.ndarray  # space category at the end (str)
    door: np.ndarray  # bool: a node-state on a door node
    vkind: np.ndarray  # '' | stair | elevator | dual
    floor_diff: np.ndarray  # signed level difference along the edge-state (0 for horizontal)
    express: np.ndarray  # bool
    spiral: np.ndarray  # int8: +1 counter-clockwise, -1 clockwise, 0 straight/unknown
    # express/local edge polylines: nodes of edge-state e are path_nodes[path_ptr[e]:...]
    path_ptr: np.ndarray
    path_nodes: np.ndarray
    # node positions (for trajectories)
    node_xy: np.ndarray  # (n_nodes, 2)
    node_level: np.ndarray
    node_floor: np.ndarray
    node_space: np.ndarray
    # moves (M,): src state -> dst state, expected turn angle (nan: none defined)
    move_src: np.ndarray
    move_dst: np.ndarray
    move_psi: np.ndarray
    key: str = ""

    @property
    def n_states(self) -> int:
        return len(self.is_edge)

    @property
    def n_moves(self) -> int:
        return len(self.move_src)

    @property
    def zeta(self) -> int:
        """Largest number of states reachable from one state (1/zeta, §8.2.4)."""
        horizontal = self.vkind[self.move_dst] != "elevator"
        horizontal &= self.vkind[self.move_dst] != "stair"
        return int(np.bincount(self.move_src[horizontal], minlength=self.n_states).max())

    @property
    def has_continuation(self) -> bool:
        """Whether edge-states lead straight on to edge-states (``StateParams.continuation``)."""
        return bool((self.is_edge[self.move_src] & self.is_edge[self.move_dst]).any())

    @property
    def eta(self) -> int:
        """Largest number of vertical edge-states reachable from one state (Eq. 8.10)."""
        vert = np.isin(self.vkind[self.move_dst], ("stair", "elevator", "dual"))
        if not vert.any():
            return 1
        return int(np.bincount(self.move_src[vert], minlength=self.n_states).max())

    def state_xy(self, which: str = "end") -> np.ndarray:
        """(S, 2) position at the end (or ``start``) of each state."""
        nodes = self.dst_node if which == "end" else self.src_node
        return self.node_xy[nodes]

    def summary(self) -> dict[str, int]:
        return {
            "states": self.n_states,
            "node_states": int((~self.is_edge).sum()),
            "edge_states": int(self.is_edge.sum()),
            "express_states": int(self.express.sum()),
            "vertical_states": int((self.vkind != "").sum()),
            "moves": self.n_moves,
            "zeta": self.zeta,
        }

    # ---- serialisation ------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """One compressed ``.npz`` (no pickles): arrays plus a JSON header."""
        path = Path(path)
        arrays: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                arrays[f.name] = v.astype(str) if v.dtype == object else v
        header = {"format": FORMAT_VERSION, "n_nodes": self.n_nodes, "key": self.key}
        arrays["_header"] = np.array(json.dumps(header))
        np.savez_compressed(path, **arrays)
        return path if path.suffix == ".npz" else path.with_suffix(path.suffix + ".npz")

    @classmethod
    def load(cls, path: str | Path) -> StateGraph:
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(str(z["_header"]))
            if header.get("format") != FORMAT_VERSION:
                raise ValueError(f"{path}: state graph format {header.get('format')}")
            kw = {}
            for f in fields(cls):
                if f.name in ("n_nodes", "key"):
                    continue
                a = z[f.name]
                kw[f.name] = a.astype(object) if a.dtype.kind == "U" else a
        return cls(n_nodes=int(header["n_nodes"]), key=str(header["key"]), **kw)


def network_key(net: RouteNetwork, params: StateParams | None = None) -> str:
    """Content hash of a route network (and state parameters): the cache key.

    Parameters
    ----------
    net : RouteNetwork
        The network whose nodes, edges and their attributes are hashed.
    params : StateParams, optional
        The state parameters, hashed too (default ``StateParams()``).

    Returns
    -------
    str
        20 hexadecimal digits, the same for equal networks and parameters.

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> from oil.routes.build import build_route_network
    >>> net = build_route_network(Building.example())
    >>> key = network_key(net)
    >>> len(key), key == network_key(build_route_network(Building.example()))
    (20, True)
    >>> key == network_key(net, StateParams(express_max_m=10.0))
    False
    """
    h = hashlib.sha1()
    for a in (net.xy, net.level, net.edges, net.length, net.floor_diff, net.door):
        h.update(np.ascontiguousarray(a).tobytes())
    for a in (net.floor, net.space, net.category, net.edge_kind, net.kind):
        h.update("\x1f".join(map(str, a.tolist())).encode())
    h.update(repr(params or StateParams()).encode())
    h.update(str(FORMAT_VERSION).encode())
    return h.hexdigest()[:20]


# ---- express edges ----------------------------------------------------------------------


def _straight(xy: np.ndarray, path: list[int], tol: float) -> bool:
    """Douglas-Peucker criterion: inner nodes within ``tol`` of the chord, in order."""
    p = xy[path]
    a, b = p[0], p[-1]
    d = b - a
    chord = float(np.hypot(*d))
    if chord < 1e-9:
        return False
    u = d / chord
    rel = p[1:-1] - a
    along = rel @ u
    across = np.abs(rel[:, 0] * u[1] - rel[:, 1] * u[0])
    prog = np.r_[0.0, along, chord]
    return bool((across <= tol).all() and (np.diff(prog) > 0).all())


def express_edges(
    net: RouteNetwork, params: StateParams | None = None
) -> list[tuple[list[int], float]]:
    """Express edges (§8.2.3): (node path of >= 3 nodes, length), one per unordered pair.

    Breadth-first search from every node over horizontal edges of one floor, extending a
    path while it stays straight; of several straight paths between two nodes the shortest.

    Parameters
    ----------
    net : RouteNetwork
        The route network.
    params : StateParams, optional
        ``express_max_m`` (longest express edge) and ``tolerance_m`` (how far inner nodes
        may lie off the chord); default ``StateParams()``.

    Returns
    -------
    list of (list of int, float)
        Each express edge's node path (lower end node first) and its length in metres,
        sorted by end-node pair.

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> from oil.routes.build import build_route_network
    >>> net = build_route_network(Building.example())
    >>> edges = express_edges(net)
    >>> len(edges), all(len(path) >= 3 for path, _ in edges)
    (39, True)
    >>> len(express_edges(net, StateParams(express_max_m=5.0))) < len(edges)
    True
    """
    p = params or StateParams()
    horiz = net.edge_kind == "horizontal"
    adj: list[list[tuple[int, float]]] = [[] for _ in range(net.n_nodes)]
    for (a, b), length in zip(net.edges[horiz].tolist(), net.length[horiz].tolist(), strict=True):
        adj[a].append((b, length))
        adj[b].append((a, length))
    best: dict[tuple[int, int], tuple[list[int], float]] = {}
    for s in range(net.n_nodes):
        queue: deque[tuple[list[int], float]] = deque([([s], 0.0)])
        while queue:
            path, length = queue.popleft()
            for v, el in adj[path[-1]]:
                total = length + el
                if v in path or total > p.express_max_m:
                    continue
                ext = [*path, v]
                if len(ext) >= 3:
                    if not _straight(net.xy, ext, p.tolerance_m):
                        continue
                    key = (min(s, v), max(s, v))
                    if key not in best or total < best[key][1] - 1e-9:
                        best[key] = (ext if s < v else ext[::-1], total)
                queue.append((ext, total))
    return [best[k] for k in sorted(best)]


# ---- building ---------------------------------------------------------------------------


def _ragged_pairs(
    left_key: np.ndarray, right_key: np.ndarray, n_keys: int
) -> tuple[np.ndarray, np.ndarray]:
    """All (i, j) with left_key[i] == right_key[j] (vectorised join)."""
    order = np.argsort(right_key, kind="stable")
    counts = np.bincount(right_key, minlength=n_keys)
    ptr = np.r_[0, np.cumsum(counts)]
    reps = counts[left_key]
    i = np.repeat(np.arange(len(left_key)), reps)
    offs = np.arange(int(reps.sum())) - np.repeat(np.cumsum(reps) - reps, reps)
    j = order[ptr[left_key[i]] + offs] if len(i) else np.empty(0, int)
    return i, j


def stair_chains(net: RouteNetwork) -> list[tuple[list[int], float]]:
    """Stairwell transits over more than one flight: chains of stair edges climbing one
    level each through shared landings (node path bottom to top, 3-D length). A stair
    motion summarises a whole transit (§8.2.5), so it matches these like a single flight.

    Parameters
    ----------
    net : RouteNetwork
        The route network (its ``stair`` edges are chained).

    Returns
    -------
    list of (list of int, float)
        Each chain's node path, bottom to top, and its 3-D length in metres.

    Examples
    --------
    Three floors and one stairwell: one chain over both flights; two floors have none.

    >>> from oil.routes.build import build_route_network
    >>> from oil.sim.building import generate_office_building
    >>> b = generate_office_building(seed=1, floors=3, rooms_per_side=1, stairwells=1)
    >>> [(len(path), round(length, 1)) for path, length in stair_chains(build_route_network(b))]
    [(3, 7.0)]
    >>> b = generate_office_building(seed=1, floors=2, rooms_per_side=1, stairwells=1)
    >>> stair_chains(build_route_network(b))
    []
    """
    st = np.flatnonzero(net.edge_kind == "stair")
    up: dict[int, list[tuple[int, float]]] = {}
    for j in st.tolist():
        a, b = (int(v) for v in net.edges[j])
        if net.level[a] > net.level[b]:
            a, b = b, a
        up.setdefault(a, []).append((b, float(net.length[j])))
    out = []
    for start in sorted(up):
        stack = [([start], 0.0)]
        while stack:
            path, length = stack.pop()
            for v, el in up.get(path[-1], []):
                ext = ([*path, v], length + el)
                if len(ext[0]) >= 3:
                    out.append(ext)
                stack.append(ext)
    return out


def _edge_tables(
    net: RouteNetwork, params: StateParams
) -> tuple[list[list[int]], np.ndarray, np.ndarray, np.ndarray]:
    """Directed edge-states: endpoints, kind, floor difference, polylines, express flag."""
    local = net.edges
    kinds = np.where(net.edge_kind == "horizontal", "", net.edge_kind).astype(object)
    exp = express_edges(net, params)
    chains = stair_chains(net)
    paths = [[int(a), int(b)] for a, b in local.tolist()] + [pth for pth, _ in exp + chains]
    lengths = np.r_[net.length, [ln for _, ln in exp + chains]]
    kind = np.r_[kinds, np.full(len(exp), "", object), np.full(len(chains), "stair", object)]
    kind = kind.astype(object)
    is_exp = np.r_[np.zeros(len(local), bool), np.ones(len(exp) + len(chains), bool)]
    # both directions
    fwd_paths = paths + [pth[::-1] for pth in paths]
    return (
        fwd_paths,
        np.r_[lengths, lengths],
        np.r_[kind, kind].astype(object),
        np.r_[is_exp, is_exp],
    )


def _landing_neighbours(
    net: RouteNetwork, landing: np.ndarray, e_kind: np.ndarray, reach: float
) -> tuple[np.ndarray, np.ndarray]:
    """(vertical edge-state, node) pairs: nodes one short horizontal edge from the landing."""
    vert = np.flatnonzero(np.isin(e_kind, ("stair", "elevator")))
    short = (net.edge_kind == "horizontal") & (net.length <= reach)
    a, b = net.edges[short, 0], net.edges[short, 1]
    ha, hb = np.r_[a, b], np.r_[b, a]  # both directions: hb is the landing side
    if reach <= 0 or not len(vert) or not len(ha):
        return np.empty(0, int), np.empty(0, int)
    k, j = _ragged_pairs(landing[vert], hb, net.n_nodes)
    return vert[k], ha[j]


def _moves(
    net: RouteNetwork,
    p: StateParams,
    node_of: np.ndarray,
    e_src: np.ndarray,
    e_dst: np.ndarray,
    e_kind: np.ndarray,
    heading: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The moves (src state, dst state, expected turn angle), each once, sorted (§8.2.4)."""
    n_nodes, n_e = net.n_nodes, len(e_src)
    nn = N_HEADINGS * n_nodes
    h = np.arange(N_HEADINGS)
    nn_src = np.repeat(np.arange(nn), N_HEADINGS)  # node-states on A -> node-states on A
    nn_dst = node_of[nn_src] * N_HEADINGS + np.tile(h, nn)
    ne_e = np.repeat(np.arange(n_e), N_HEADINGS)  # node-states on A -> edge-states from A
    ne_src = e_src[ne_e] * N_HEADINGS + np.tile(h, n_e)
    en_e = ne_e  # edge-state A->B -> node-states on B
    en_dst = e_dst[en_e] * N_HEADINGS + np.tile(h, n_e)
    i, j = _ragged_pairs(e_dst, e_src, n_nodes)  # edge A->B -> edge B->C, C != A
    keep = (e_dst[j] != e_src[i]) & p.continuation
    i, j = i[keep], j[keep]
    vi, vn = _landing_neighbours(net, e_src, e_kind, p.landing_reach_m)  # near -> vertical
    wi, wn = _landing_neighbours(net, e_dst, e_kind, p.landing_reach_m)  # vertical -> near
    move_src = np.r_[
        nn_src,
        ne_src,
        nn + en_e,
        nn + i,
        (vn[:, None] * N_HEADINGS + h).ravel(),
        np.repeat(nn + wi, N_HEADINGS),
    ]
    move_dst = np.r_[
        nn_dst,
        nn + ne_e,
        en_dst,
        nn + j,
        np.repeat(nn + vi, N_HEADINGS),
        (wn[:, None] * N_HEADINGS + h).ravel(),
    ]
    move_psi = heading[move_dst] - heading[move_src]
    move_psi = np.angle(np.exp(1j * move_psi))  # wrap to (-pi, pi]
    order = np.lexsort((move_dst, move_src))
    pairs = np.column_stack([move_src[order], move_dst[order]])
    order = order[np.r_[True, (np.diff(pairs, axis=0) != 0).any(1)]]  # each move once

    return move_src[order], move_dst[order], move_psi[order]


def build_state_graph(net: RouteNetwork, params: StateParams | None = None) -> StateGraph:
    """The state graph of ``net`` (§8.2.3; see the module docstring).

    Parameters
    ----------
    net : RouteNetwork
        The building's route network.
    params : StateParams or None, default=None
        The state-model parameters (None: the defaults).

    Returns
    -------
    StateGraph
        Eight heading node-states per node, the edge-states and the moves between them.

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> from oil.routes.build import build_route_network
    >>> net = build_route_network(Building.example())
    >>> g = build_state_graph(net)
    >>> g.n_nodes, g.n_states == 8 * g.n_nodes + int(g.is_edge.sum())
    (14, True)
    """
    p = params or StateParams()
    n_nodes = net.n_nodes
    paths, e_len, e_kind, e_exp = _edge_tables(net, p)
    n_e = len(paths)
    e_src = np.array([pth[0] for pth in paths], int)
    e_dst = np.array([pth[-1] for pth in paths], int)
    d = net.xy[e_dst] - net.xy[e_src]
    e_head = np.arctan2(d[:, 1], d[:, 0])
    vertical = np.isin(e_kind, ("stair", "elevator")) | (np.hypot(d[:, 0], d[:, 1]) < 1e-6)
    e_head[vertical] = np.nan
    e_fd = net.level[e_dst] - net.level[e_src]

    nn = N_HEADINGS * n_nodes
    node_of = np.repeat(np.arange(n_nodes), N_HEADINGS)
    hq = np.tile(np.arange(N_HEADINGS), n_nodes)
    is_edge = np.r_[np.zeros(nn, bool), np.ones(n_e, bool)]
    src_node = np.r_[node_of, e_src]
    dst_node = np.r_[node_of, e_dst]
    heading = np.r_[hq * (np.pi / 4), e_head]
    ptr = np.r_[0, np.cumsum([len(pth) for pth in paths])].astype(np.int64)
    flat = np.array([v for pth in paths for v in pth], np.int64)

    move_src, move_dst, move_psi = _moves(net, p, node_of, e_src, e_dst, e_kind, heading)

    floor = np.r_[net.floor[node_of], net.floor[e_dst]].astype(object)
    return StateGraph(
        n_nodes=n_nodes,
        is_edge=is_edge,
        node=np.r_[node_of, np.full(n_e, -1)],
        heading_q=np.r_[hq, np.full(n_e, -1)],
        src_node=src_node,
        dst_node=dst_node,
        heading=heading,
        length=np.r_[np.zeros(nn), e_len],
        level=net.level[dst_node].astype(int),
        floor=floor,
        space=net.space[dst_node].astype(object),
        category=net.category[dst_node].astype(object),
        door=np.r_[net.door[node_of].astype(bool), np.zeros(n_e, bool)],
        vkind=np.r_[np.full(nn, "", object), e_kind].astype(object),
        floor_diff=np.r_[np.zeros(nn, int), e_fd].astype(int),
        express=np.r_[np.zeros(nn, bool), e_exp],
        spiral=np.zeros(nn + n_e, np.int8),
        path_ptr=ptr,
        path_nodes=flat,
        node_xy=np.asarray(net.xy, float),
        node_level=np.asarray(net.level, int),
        node_floor=net.floor.astype(object),
        node_space=net.space.astype(object),
        move_src=move_src,
        move_dst=move_dst,
        move_psi=move_psi,
        key=network_key(net, p),
    )


def cached_state_graph(
    net: RouteNetwork, cache_dir: str | Path | None, params: StateParams | None = None
) -> StateGraph:
    """The state graph of ``net``, loaded from ``cache_dir/<key>.npz`` or built and saved.

    Parameters
    ----------
    net : RouteNetwork
        The route network.
    cache_dir : str or Path or None
        Where graphs are cached as ``states-<network_key>.npz``; None: always build.
    params : StateParams, optional
        The state parameters (default ``StateParams()``).

    Returns
    -------
    StateGraph
        The graph, equal to ``build_state_graph(net, params)``.

    Examples
    --------
    >>> import tempfile
    >>> from oil.floorplan.model import Building
    >>> from oil.routes.build import build_route_network
    >>> net = build_route_network(Building.example())
    >>> with tempfile.TemporaryDirectory() as d:
    ...     built, loaded = cached_state_graph(net, d), cached_state_graph(net, d)
    ...     files = [p.name for p in Path(d).iterdir()]
    >>> files == [f"states-{network_key(net)}.npz"], loaded.n_states == built.n_states
    (True, True)
    """
    key = network_key(net, params)
    if cache_dir is None:
        return build_state_graph(net, params)
    path = Path(cache_dir) / f"states-{key}.npz"
    if path.exists():
        try:
            g = StateGraph.load(path)
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
            g = None  # truncated or overwritten (a device's storage): built again below
        if g is not None and g.key == key:
            return g
    g = build_state_graph(net, params)
    # A temporary name of this writer's own: two processes building the same graph at once
    # (two apps, or an app and its service, on one cache directory) each replace the file
    # whole; with one shared name one of them found it gone (FileNotFoundError). Saving is
    # only a cache: a full disk or a read-only directory costs the copy, not the graph.
    tmp = path.with_name(f"{path.stem}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp.npz")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        g.save(tmp)
        tmp.replace(path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        log.warning("cannot keep the state graph in %s (%s): built, not cached", path, exc)
    return g
