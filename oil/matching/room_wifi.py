"""WiFi fusion with per-room fingerprints: a scan as an extra emission factor on the states.

The thesis leaves radio out of the matcher (future work, §8.5). With the per-room
fingerprints the service learns from organic binds (chapter 3, a
:class:`~oil.fingerprint.database.FingerprintDB`), a scan taken at time t adds to the
emission of the motion covering t, on each state, the log-likelihood of the scan given the
room the user is in at t on that state (Eq. 2.4 or 4.3, the service's naive-Bayes
localizer), tempered and floored:

    log f(scan | room) = log(eps + (1 - eps) exp((L_room - max L) / T))

``T`` (:meth:`RoomWiFi.fit_temperature`) undoes the naive-Bayes over-confidence, learned
from held-out bind scans; ``eps`` keeps a scan that matches nowhere well from vetoing the
motion. A state whose room has no fingerprint gets the mean factor of its floor's
fingerprinted rooms (it says where the floor is, not where on it). On an edge-state the room
is the one at the scan's fraction of the motion along the edge (the nearest of
``n_frac`` points). Per-cell fingerprints (:mod:`oil.matching.wifi`) need scans with
positions, which organic room binds do not carry.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from oil.localize.naive_bayes import NaiveBayesLocalizer
from oil.matching.model import Observation
from oil.matching.states import N_HEADINGS, StateGraph

__all__ = ["RoomWiFi"]


def _logmeanexp(a: np.ndarray) -> float:
    m = float(a.max())
    return m + float(np.log(np.mean(np.exp(a - m))))


class RoomWiFi:
    """Room-level WiFi emission factors over a state graph.

    Parameters
    ----------
    graph : StateGraph
    localizer : NaiveBayesLocalizer
        Fitted on the per-room fingerprints (the spaces named as in the floor plan).
    temperature : float, default=1.0
        Divides the rooms' log-likelihoods (:meth:`fit_temperature`).
    eps : float, default=1e-3
        Floor of the factor relative to the best room.
    n_frac : int, default=5
        Points along an edge-state at which its room is looked up.

    Examples
    --------
    >>> from oil.fingerprint import FingerprintDB
    >>> from oil.matching.states import build_state_graph
    >>> from oil.routes.build import build_route_network
    >>> from oil.sim.building import generate_office_building
    >>> b = generate_office_building(seed=1, floors=2, rooms_per_side=1, stairwells=1)
    >>> g = build_state_graph(build_route_network(b))
    >>> db = FingerprintDB()
    >>> for k, s in enumerate(sorted(set(g.node_space.tolist()))):
    ...     db.add_scans(s, [{"ap": -40.0 - 3 * k}] * 5)
    >>> wifi = RoomWiFi(g, NaiveBayesLocalizer().fit(db))
    >>> f = wifi.space_factor({"ap": -40.0})
    >>> wifi.state_factor(f, 1.0).shape == (g.n_states,), round(float(f.max()), 6)
    (True, 0.0)
    """

    def __init__(
        self,
        graph: StateGraph,
        localizer: NaiveBayesLocalizer,
        *,
        temperature: float = 1.0,
        eps: float = 1e-3,
        n_frac: int = 5,
    ) -> None:
        if temperature <= 0 or not 0 < eps < 1 or n_frac < 2:
            raise ValueError("RoomWiFi: need temperature > 0, 0 < eps < 1, n_frac >= 2")
        self.graph = graph
        self.localizer = localizer
        self.temperature = temperature
        self.eps = eps
        ids = localizer.arrays_.space_ids
        index = {s: i for i, s in enumerate(ids)}
        node_room = np.array([index.get(s, -1) for s in graph.node_space.tolist()])
        self._room_at = node_room[self._nodes_at(n_frac)]  # (n_frac, N), -1: no fingerprint
        floors = np.unique(graph.node_floor)
        self._floor_of = np.searchsorted(floors, graph.floor)  # state -> floor index
        room_floor = np.full(len(ids), -1)
        have = node_room >= 0
        room_floor[node_room[have]] = np.searchsorted(floors, graph.node_floor[have])
        self._floor_rooms = [np.flatnonzero(room_floor == k) for k in range(len(floors))]

    def _nodes_at(self, n_frac: int) -> np.ndarray:
        """(n_frac, N) the node nearest to each fraction along each state's path."""
        g = self.graph
        out = np.repeat(g.dst_node[None, :], n_frac, axis=0)
        n_edge = g.n_states - N_HEADINGS * g.n_nodes
        fr = np.linspace(0.0, 1.0, n_frac)
        for e in range(n_edge):  # once per graph; paths are short
            path = g.path_nodes[g.path_ptr[e] : g.path_ptr[e + 1]]
            pts = g.node_xy[path]
            seg = np.r_[0.0, np.cumsum(np.hypot(*np.diff(pts, axis=0).T))]
            rel = seg / seg[-1] if seg[-1] > 0 else np.linspace(0.0, 1.0, len(path))
            k = np.abs(rel[None, :] - fr[:, None]).argmin(axis=1)
            out[:, N_HEADINGS * g.n_nodes + e] = path[k]
        return out

    def room_log_likelihood(self, scan: Mapping[str, float]) -> np.ndarray:
        """(rooms,) the localizer's log-likelihood of ``scan`` ({ap: dBm}) per room."""
        loc = self.localizer
        pairs = [(loc.ap_index_[a], v) for a, v in scan.items() if a in loc.ap_index_]
        n = loc.arrays_.n_spaces
        if not pairs:
            return np.zeros(n)
        cols = np.array([p[0] for p in pairs], dtype=np.intp)
        rssi = np.array([p[1] for p in pairs], float)
        return np.asarray(loc.log_likelihoods(cols, rssi)[0], float)

    def _robust(self, ll: np.ndarray, temperature: float, eps: float) -> np.ndarray:
        z = (ll - ll.max()) / temperature
        return np.logaddexp(np.log(eps), np.log1p(-eps) + z)

    def space_factor(self, scan: Mapping[str, float]) -> np.ndarray:
        """(rooms,) ``log f(scan | room)``, 0 at the best room."""
        return self._robust(self.room_log_likelihood(scan), self.temperature, self.eps)

    def state_factor(self, space_f: np.ndarray, frac: float) -> np.ndarray:
        """(N,) the factor on each state, its room taken at ``frac`` (0..1) of the motion."""
        k = int(round(float(np.clip(frac, 0.0, 1.0)) * (len(self._room_at) - 1)))
        rooms = self._room_at[k]
        floor_f = np.array([_logmeanexp(space_f[r]) if len(r) else 0.0 for r in self._floor_rooms])
        return np.where(rooms >= 0, space_f[np.maximum(rooms, 0)], floor_f[self._floor_of])

    def timed(self, scan: Mapping[str, float], t: float) -> Callable[[Observation], np.ndarray]:
        """The factor of a scan at time ``t`` as a function of the observation covering it
        (for :meth:`OnlineTracker.add_timed_emission`)."""
        space_f = self.space_factor(scan)

        def factor(o: Observation) -> np.ndarray:
            frac = (t - o.start_s) / o.duration_s if o.duration_s > 0 else 1.0
            return self.state_factor(space_f, frac)

        return factor

    def fit_temperature(
        self,
        scans: Sequence[Mapping[str, float]],
        rooms: Sequence[str],
        temperatures: np.ndarray | None = None,
    ) -> float:
        """The temperature maximising the mean log posterior (uniform prior over rooms) of
        held-out scans' true rooms; sets and returns it."""
        ids = {s: i for i, s in enumerate(self.localizer.arrays_.space_ids)}
        keep = [(s, ids[r]) for s, r in zip(scans, rooms, strict=True) if r in ids]
        if not keep:
            raise ValueError("fit_temperature: no scan of a fingerprinted room")
        ll = np.array([self.room_log_likelihood(s) for s, _ in keep])
        truth = np.array([r for _, r in keep])
        temps = np.geomspace(0.5, 64.0, 19) if temperatures is None else temperatures
        best, arg = -np.inf, self.temperature
        for temp in temps:
            f = np.array([self._robust(row, float(temp), self.eps) for row in ll])
            lp = f[np.arange(len(f)), truth] - np.logaddexp.reduce(f, axis=1)
            if float(lp.mean()) > best:
                best, arg = float(lp.mean()), float(temp)
        self.temperature = arg
        return arg
