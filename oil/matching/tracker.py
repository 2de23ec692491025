"""The trajectory matcher as an estimator (thesis §8.3): online tracking and batch matching.

:class:`OnlineTracker` is what a device runs: feed unit motions as they come
(:meth:`~OnlineTracker.update`), optionally with an extra log-emission per motion (the hook
for WiFi fusion: ``extra_log_emis``), read the current estimate (the forward filter's mode,
:attr:`~OnlineTracker.current`) and the Viterbi trajectory so far
(:meth:`~OnlineTracker.trajectory`). :class:`TrajectoryMatcher` decodes whole sequences with
the same code and learns the walking speed by hard EM (Viterbi training, §8.3.2).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from oil.matching.decode import OnlineDecoder, forward_backward
from oil.matching.model import (
    MatchConfig,
    MatchModel,
    Observation,
    observations_from_motions,
    precondition,
)
from oil.matching.states import N_HEADINGS, StateGraph

_EDGE_KINDS = ("walk", "stair", "lift")

__all__ = ["Estimate", "OnlineTracker", "Trajectory", "TrajectoryMatcher", "stable_prefix"]


@dataclass(frozen=True)
class Estimate:
    """A point estimate: where the user is at ``t`` and the state's probability.

    Parameters
    ----------
    t : float
        Time (s) of the estimate.
    state : int
        The state of the state graph (``-1``: lost).
    x, y : float
        Position (m, the floor plan's frame).
    floor, space : str
        The floor's and the enclosing space's names.
    probability : float
        The state's filtered probability.

    Examples
    --------
    >>> e = Estimate(6.0, 136, 11.0, 2.5, "F1", "R2", 0.04)
    >>> e.floor, e.space, (e.x, e.y)
    ('F1', 'R2', (11.0, 2.5))
    """

    t: float
    state: int
    x: float
    y: float
    floor: str
    space: str
    probability: float


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A trajectory sampled at a fixed rate: (time, x, y, floor, space, probability).

    Parameters
    ----------
    t, x, y : array (K,)
        Sample times (s) and positions (m).
    floor, level, space : array (K,)
        Floor name, level and enclosing space of each sample.
    probability : array (K,)
        Each sample's state probability (``nan``: not computed).
    states : array (T + 1,)
        The state path, one per observation (x_0 first).

    Examples
    --------
    >>> tr = Trajectory(np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0, 1.0]),
    ...                 np.zeros(3), np.array(["F1", "F1", "F2"]), np.array([0, 0, 1]),
    ...                 np.array(["C", "C", "S"]), np.full(3, 0.5), np.array([3, 5]))
    >>> len(tr), tr.rows()[1]
    (3, (1.0, 1.0, 0.0, 'F1', 'C', 0.5))
    >>> [f["properties"]["floor"] for f in tr.to_geojson()["features"]]  # one line per floor
    ['F1', 'F2']
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    floor: np.ndarray  # str
    level: np.ndarray
    space: np.ndarray  # str
    probability: np.ndarray
    states: np.ndarray  # per observation (x_0 first)

    def __len__(self) -> int:
        return len(self.t)

    def rows(self) -> list[tuple[float, float, float, str, str, float]]:
        return [
            (float(a), float(b), float(c), str(d), str(e), float(f))
            for a, b, c, d, e, f in zip(
                self.t, self.x, self.y, self.floor, self.space, self.probability, strict=True
            )
        ]

    def to_geojson(self) -> dict[str, Any]:
        """A FeatureCollection: one LineString per stay on a floor, with its times."""
        feats = []
        if len(self.t):
            cut = np.flatnonzero(self.floor[1:] != self.floor[:-1]) + 1
            for a, b in zip(np.r_[0, cut], np.r_[cut, len(self.t)], strict=True):
                coords = np.column_stack([self.x[a:b], self.y[a:b]]).round(3).tolist()
                if len(coords) == 1:
                    coords = coords * 2
                feats.append(
                    {
                        "type": "Feature",
                        "geometry": {"type": "LineString", "coordinates": coords},
                        "properties": {
                            "floor": str(self.floor[a]),
                            "level": int(self.level[a]),
                            "t_start": float(self.t[a]),
                            "t_end": float(self.t[b - 1]),
                            "times": self.t[a:b].round(3).tolist(),
                            "spaces": self.space[a:b].tolist(),
                            "probability": self.probability[a:b].round(4).tolist(),
                        },
                    }
                )
        return {"type": "FeatureCollection", "features": feats}


def stable_prefix(obs: Sequence[Observation]) -> int:
    """How many leading preconditioned observations later motions cannot change.

    A trailing stationary, stair or lift motion may still merge with the next one, and a
    turn after a stair transit may be a landing inside a flight (see ``precondition``).

    Parameters
    ----------
    obs : sequence of Observation
        Preconditioned observations, in time order.

    Returns
    -------
    int
        The length of the prefix that is final.

    Examples
    --------
    >>> walk, stand = Observation("walk", 0.0, 5.0), Observation("stationary", 5.0, 8.0)
    >>> stable_prefix([walk, stand]), stable_prefix([stand, walk]), stable_prefix([])
    (1, 2, 0)
    """
    n = len(obs)
    if n == 0:
        return 0
    last = obs[-1].kind
    if last in ("stationary", "stair", "lift"):
        return n - 1
    if last == "turn" and n >= 2 and obs[-2].kind == "stair":
        return n - 2
    return n


def _positions(
    graph: StateGraph, states: np.ndarray, obs: Sequence[Observation], t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """x, y, level, floor, space of the path ``states`` (x_0 first) at times ``t``."""
    g = graph
    starts = np.array([o.start_s for o in obs])
    ends = np.array([o.end_s for o in obs])
    k = np.searchsorted(starts, t, side="right")  # 0: before the first motion (x_0)
    node = g.dst_node[states[k]]  # default: at the end of the current/last state
    x, y = g.node_xy[node, 0].copy(), g.node_xy[node, 1].copy()
    level = g.node_level[node].copy()
    floor = g.node_floor[node].astype(object)
    space = g.node_space[node].astype(object)
    for j in np.unique(k[k > 0]):
        s = int(states[j])
        if not g.is_edge[s]:
            continue
        o = obs[j - 1]
        sel = np.flatnonzero((k == j) & (t < ends[j - 1]))
        if not len(sel):
            continue
        frac = np.clip((t[sel] - o.start_s) / max(o.duration_s, 1e-9), 0, 1)
        e = s - N_HEADINGS * g.n_nodes
        path = g.path_nodes[g.path_ptr[e] : g.path_ptr[e + 1]]
        pts = g.node_xy[path]
        seg = np.r_[0.0, np.cumsum(np.hypot(*np.diff(pts, axis=0).T))]
        along = frac * seg[-1] if seg[-1] > 0 else frac
        ref = seg if seg[-1] > 0 else np.linspace(0, 1, len(path))
        x[sel] = np.interp(along, ref, pts[:, 0])
        y[sel] = np.interp(along, ref, pts[:, 1])
        first = frac < 0.5
        level[sel] = np.where(first, g.node_level[path[0]], g.node_level[path[-1]])
        floor[sel] = np.where(first, g.node_floor[path[0]], g.node_floor[path[-1]])
        space[sel] = np.where(first, g.node_space[path[0]], g.node_space[path[-1]])
    return x, y, level, floor, space, k


class OnlineTracker:
    """Online trajectory matching over a state graph (the device's estimator).

    Parameters
    ----------
    graph : StateGraph
        Built once per route-network version (``oil.matching.states``).
    config : MatchConfig, optional
        Model parameters (thesis defaults).
    mu_s : float, optional
        A learned walking speed overriding ``config.mu_s`` (e.g. ``TrajectoryMatcher.mu_s_``).
    model : MatchModel, optional
        A model to share (its cached transition matrices) between trackers.

    Examples
    --------
    A walk along the example building's corridor, a left turn and a walk into a room:

    >>> from oil.floorplan.model import Building
    >>> from oil.motion.segmentation import UnitMotion
    >>> from oil.routes.build import build_route_network
    >>> from oil.matching.states import build_state_graph
    >>> graph = build_state_graph(build_route_network(Building.example()))
    >>> walk = [UnitMotion("Walking,Straight,Flat", 0.0, 6.0, ""),
    ...         UnitMotion("Walking,LeftTurn,Flat", 6.0, 7.5, "", 90.0),
    ...         UnitMotion("Walking,Straight,Flat", 7.5, 12.0, "")]
    >>> tracker = OnlineTracker(graph)
    >>> [tracker.update(m).space for m in walk]  # the filtered estimate after each motion
    ['R2', 'R2', 'C']
    >>> tracker.n_steps, tracker.lost, len(tracker.trajectory())  # 12 s at 3 Hz
    (3, False, 37)
    """

    def __init__(
        self,
        graph: StateGraph,
        config: MatchConfig | None = None,
        *,
        mu_s: float | None = None,
        model: MatchModel | None = None,
    ) -> None:
        self.graph = graph
        self.config = config or MatchConfig()
        self.mu_s = mu_s
        self.model = model if model is not None else MatchModel(graph, self.config)
        self._junctions = not graph.has_continuation
        self.reset()

    def reset(self, log_prior: np.ndarray | None = None) -> OnlineTracker:
        """Start over from ``log_prior`` over x_0 (default uniform, ``MatchModel.prior``)."""
        prior = self.model.prior() if log_prior is None else np.asarray(log_prior, float)
        self.log_prior_ = prior
        self._dec = self._decoder(prior)
        # finished segments (a restart after losing track): paths and first observations
        self._segments: list[tuple[int, np.ndarray, np.ndarray]] = []
        self._seg_start = 0
        self._seg_prior = prior
        self.recoveries_ = 0
        self._closed_score = 0.0  # Viterbi scores of the finished segments
        self.raw_: list[Observation] = []
        self._raw_done = 0  # raw observations consumed by committed ones
        self.observations_: list[Observation] = []
        self._extra: list[np.ndarray | None] = []
        self._rates: list[tuple[float, float] | None] = []  # learned walk rate per step
        self._pending_extra: dict[int, np.ndarray] = {}
        self._timed: list[tuple[float, Callable[[Observation], np.ndarray]]] = []
        self.step_log_likelihood_: list[float] = []
        return self

    # -- feeding
    def update(self, motions: Any, extra_log_emis: np.ndarray | None = None) -> Estimate:
        """Add one or more unit motions (or observations); return the current estimate.

        ``extra_log_emis`` (N,) is added to the emission of the (last) motion given: an
        independent observation at its end, e.g. ``log p(wifi scan | state)``.
        """
        items = motions if isinstance(motions, Sequence) else [motions]
        for m in items:
            if isinstance(m, Observation):
                self.raw_.append(m)
            else:
                self.raw_ += observations_from_motions([m], self.config)
        if extra_log_emis is not None:
            self._pending_extra[len(self.raw_) - 1] = np.asarray(extra_log_emis, float)
        self._commit(flush=False)
        return self.current

    def add_timed_emission(self, t: float, factor: Callable[[Observation], np.ndarray]) -> None:
        """An independent observation at time ``t`` (e.g. a WiFi scan): ``factor(o)`` (N,)
        is added to the log-emission of the committed observation ``o`` covering ``t``
        (the first one ending at or after it), computed when ``o`` is committed.

        Examples
        --------
        >>> from oil.matching.states import build_state_graph
        >>> from oil.motion.segmentation import UnitMotion
        >>> from oil.routes.build import build_route_network
        >>> from oil.sim.building import generate_office_building
        >>> b = generate_office_building(seed=1, floors=2, rooms_per_side=1, stairwells=1)
        >>> g = build_state_graph(build_route_network(b))
        >>> top = g.level == g.level.max()
        >>> tr = OnlineTracker(g)
        >>> tr.add_timed_emission(1.0, lambda o: np.where(top, 0.0, -30.0))  # "upstairs"
        >>> tr.update(UnitMotion("DoorOpen", 0.0, 1.5, "")).floor == g.floor[top][0]
        True
        """
        self._timed.append((float(t), factor))
        self._timed.sort(key=lambda x: x[0])

    def _take_timed(self, o: Observation) -> np.ndarray | None:
        out = None
        while self._timed and self._timed[0][0] <= o.end_s + 1e-9:
            f = self._timed.pop(0)[1](o)
            out = f if out is None else out + f
        return out

    def flush(self) -> Estimate:
        """Commit motions held back for possible merging (end of a sequence)."""
        self._commit(flush=True)
        return self.current

    def peek(self) -> OnlineTracker:
        """A copy with the motions held back for merging committed as they stand (as
        :meth:`flush` would), this tracker left as it is: the estimate from every motion
        completed so far. A stair flight is held until the motion after it, so without
        this the path would wait a whole multi-floor transit for the stairs' evidence.

        The copy shares the model and the decoder's past (its arrays are not changed in
        place), so it costs the held motions' decoder steps, nothing more.

        Returns
        -------
        OnlineTracker
            The copy; read its :meth:`best_path`, ``observations_`` or :attr:`current`.

        Examples
        --------
        >>> from oil.matching.states import build_state_graph
        >>> from oil.motion.segmentation import UnitMotion
        >>> from oil.routes.build import build_route_network
        >>> from oil.sim.building import generate_office_building
        >>> b = generate_office_building(seed=1, floors=2, rooms_per_side=1, stairwells=1)
        >>> tr = OnlineTracker(build_state_graph(build_route_network(b)))
        >>> _ = tr.update([UnitMotion("Walking,Straight,Flat", 0.0, 4.0, ""),
        ...                UnitMotion("Walking,Straight,StairUp", 4.0, 15.0, "")])
        >>> [o.kind for o in tr.observations_], [o.kind for o in tr.peek().observations_]
        (['walk'], ['walk', 'stationary', 'stair'])
        >>> len(tr.observations_)  # unchanged
        1
        """
        view = copy.copy(self)
        dec = copy.copy(self._dec)
        dec._backs = list(dec._backs)
        view._dec = dec
        for name in ("observations_", "_extra", "_rates", "step_log_likelihood_", "_segments"):
            setattr(view, name, list(getattr(self, name)))
        view._timed = list(self._timed)
        view._pending_extra = dict(self._pending_extra)
        view._commit(flush=True)
        return view

    def _commit(self, flush: bool) -> None:
        # preconditioning is local: only the raw motions not yet consumed are redone
        pre = precondition(self.raw_[self._raw_done :], self.config)
        n_stable = len(pre) if flush else stable_prefix(pre)
        # extra emissions attach to the preconditioned observation covering their motion
        ends = np.array([o.end_s for o in pre])
        for i in range(n_stable):
            o = pre[i]
            extra = None
            for r, e in list(self._pending_extra.items()):
                raw_end = self.raw_[r].end_s
                j = int(np.searchsorted(ends, raw_end - 1e-9))
                if j <= i:
                    extra = e if extra is None else extra + e
                    del self._pending_extra[r]
            if self._timed:
                timed = self._take_timed(o)
                if timed is not None:
                    extra = timed if extra is None else extra + timed
            prev = self.observations_[-1].kind if self.observations_ else ""
            if self._junctions and o.kind in _EDGE_KINDS and prev in _EDGE_KINDS:
                self._step(Observation("stationary", o.start_s, o.start_s), None)
            self._step(o, extra)
        if n_stable:
            last_end = pre[n_stable - 1].end_s + 1e-9
            while self._raw_done < len(self.raw_) and self.raw_[self._raw_done].end_s <= last_end:
                self._raw_done += 1

    def _decoder(self, prior: np.ndarray) -> OnlineDecoder:
        stay = Observation("stationary", 0.0, 0.0)
        dec = OnlineDecoder(self.model.transitions(stay), prior, beam=self.config.beam)
        dec.step(np.zeros(self.model.n_states))  # x_0: the prior alone
        return dec

    def _step(self, o: Observation, extra: np.ndarray | None) -> None:
        """One decoder step for one committed observation; if no state stays compatible,
        the path so far is kept and matching restarts from the uniform prior."""
        rate = self.walk_rate(o) if o.kind == "walk" and self.config.online_rate else None
        dec = self._dec
        dtype = dec.dtype if extra is None else np.float64  # the sum in float64, rounded once
        after_walk = bool(self.observations_) and self.observations_[-1].kind == "walk"
        emis = self.model.log_emission(o, self.mu_s, rate=rate, dtype=dtype, after_walk=after_walk)
        if extra is not None:
            emis = emis + extra
        trans = self.model.transitions(o)
        before = dec.log_likelihood
        saved = (dec._delta, dec._alpha, dec._delta_offset, dec.log_likelihood, dec.n_steps)
        dec.step(emis, log_trans=trans)
        if np.isfinite(before) and not np.isfinite(dec.log_likelihood):
            fresh = self._decoder(self.model.prior())
            fresh.step(emis, log_trans=trans)
            if np.isfinite(fresh.log_likelihood):  # restart: close the segment so far
                dec._delta, dec._alpha, dec._delta_offset, dec.log_likelihood, dec.n_steps = saved
                dec._backs.pop()
                closed = dec.best_path()
                self._closed_score += closed.log_score
                self._segments.append((self._seg_start, self._seg_prior, closed.states))
                self._seg_start = len(self.observations_)
                self._seg_prior = self.model.prior()
                self._dec = fresh
                self.recoveries_ += 1
                before = 0.0
        self.step_log_likelihood_.append(self._dec.log_likelihood - before)
        self.observations_.append(o)
        self._extra.append(extra)
        self._rates.append(rate)

    def walk_rate(self, obs: Observation) -> tuple[float, float]:
        """The user's stride (m/step) or walking speed (m/s), whichever ``obs`` is measured
        in, learned from the walks of the Viterbi path so far (beyond the thesis): the
        Gaussian posterior (mean, variance) of ``L = rate * units + e`` over the decoded
        walk edges, ``e ~ N(0, (rate_jitter * r0 * units)^2 + sigma_d_min^2)``, from the
        prior ``N(r0, (rate_prior_rel * r0)^2)``; the mean is kept within 0.6-1.4 r0."""
        c, m = self.config, self.model
        _, by_steps = m.walk_units(obs)
        r0 = self.mu_s if (self.mu_s is not None and not by_steps) else m.prior_rate(by_steps)
        prec = 1.0 / (c.rate_prior_rel * r0) ** 2
        num = r0 * prec
        walks = [i for i, o in enumerate(self.observations_) if o.kind == "walk"]
        if walks and not self.lost:
            states = self.best_path()[1:]
            for i in walks:
                u, steps_i = m.walk_units(self.observations_[i])
                if steps_i != by_steps or states[i] < 0:
                    continue
                var = (c.rate_jitter * r0 * u) ** 2 + c.sigma_d_min**2
                prec += u * u / var
                num += u * float(self.graph.length[states[i]]) / var
        return float(np.clip(num / prec, 0.6 * r0, 1.4 * r0)), 1.0 / prec

    # -- reading
    @property
    def n_steps(self) -> int:
        return len(self.observations_)

    @property
    def posterior(self) -> np.ndarray:
        """Filtered p(x_t | z_{1:t}) over the states (all zeros if nothing matches)."""
        return self._dec.posterior

    @property
    def lost(self) -> bool:
        """True when no state is compatible with the motions so far."""
        return not np.isfinite(self._dec.log_likelihood)

    @property
    def viterbi_score(self) -> float:
        """log p(x_{0:T}, z_{1:T}) of the Viterbi path so far, over the joined segments
        (-inf: lost): the score Eq. 8.12 maximises."""
        dec = self._dec
        if dec._delta is None:
            return self._closed_score + float(np.max(dec.log_prior))
        return self._closed_score + dec._delta_offset + float(np.max(dec._delta))

    @property
    def log_likelihood(self) -> float:
        """The forward log-likelihood of the current segment's motions."""
        return float(self._dec.log_likelihood)

    @property
    def current(self) -> Estimate:
        """The forward filter's most probable state now (the causal estimate)."""
        post = self.posterior
        s = int(np.argmax(post))
        g = self.graph
        node = g.dst_node[s]
        t = self.observations_[-1].end_s if self.observations_ else 0.0
        return Estimate(
            t,
            s,
            float(g.node_xy[node, 0]),
            float(g.node_xy[node, 1]),
            str(g.node_floor[node]),
            str(g.node_space[node]),
            float(post[s]),
        )

    def best_path(self) -> np.ndarray:
        """Viterbi states x_0..x_T of the committed observations (segments joined after a
        restart; each restart's own x_0 dropped)."""
        parts = [seg[2] if k == 0 else seg[2][1:] for k, seg in enumerate(self._segments)]
        cur = self._dec.best_path().states
        parts.append(cur if not self._segments else cur[1:])
        return np.concatenate(parts)

    def trajectory(
        self, hz: float = 3.0, *, smoothed: bool = True, t_end: float | None = None
    ) -> Trajectory:
        """The Viterbi trajectory sampled at ``hz`` (3 Hz, §8.4.2), with each sample's
        state probability: smoothed (forward-backward) or, if ``smoothed=False``, none
        computed (``nan``)."""
        states = self.best_path()
        obs = self.observations_
        end = t_end if t_end is not None else (obs[-1].end_s if obs else 0.0)
        t = np.arange(0.0, end + 1e-9, 1.0 / hz)
        x, y, level, floor, space, k = _positions(self.graph, states, obs, t)
        prob = np.full(len(t), np.nan)
        if smoothed and states[0] >= 0:
            post = self.smoothed_posteriors()
            prob = post[k, states[k]]
        return Trajectory(t, x, y, floor, level, space, prob, states)

    def smoothed_posteriors(self) -> np.ndarray:
        """p(x_t | z_{1:T}) for t = 0..T (T+1, N), by forward-backward per segment."""
        bounds = [(a, pr) for a, pr, _ in self._segments] + [(self._seg_start, self._seg_prior)]
        ends = [a for a, _ in bounds[1:]] + [len(self.observations_)]
        rows = []
        for k, ((a, prior), b) in enumerate(zip(bounds, ends, strict=True)):
            post = self._segment_posteriors(prior, a, b)
            rows.append(post if k == 0 else post[1:])
        return np.concatenate(rows)

    def _segment_posteriors(self, prior: np.ndarray, a: int, b: int) -> np.ndarray:
        n = self.model.n_states
        obs, extra, rates = self.observations_[a:b], self._extra[a:b], self._rates[a:b]
        emis = np.zeros((len(obs) + 1, n))
        for i, (o, e, r) in enumerate(zip(obs, extra, rates, strict=True), start=1):
            after_walk = a + i >= 2 and self.observations_[a + i - 2].kind == "walk"
            emis[i] = self.model.log_emission(o, self.mu_s, rate=r, after_walk=after_walk)
            if e is not None:
                emis[i] += e
        trans = [self.model.transitions(o) for o in obs]
        if not trans:
            return np.exp(prior)[None, :]
        return forward_backward(prior, trans, emis)


class TrajectoryMatcher:
    """Batch trajectory matching and hard-EM learning of the walking speed (§8.3).

    Parameters
    ----------
    graph : StateGraph
    config : MatchConfig, optional
    max_iter : int, default 10
        Hard-EM iterations at most.
    tol : float, default 1e-3
        Stop when the walking speed changes less than this (m/s).

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> from oil.motion.segmentation import UnitMotion
    >>> from oil.routes.build import build_route_network
    >>> from oil.matching.states import build_state_graph
    >>> graph = build_state_graph(build_route_network(Building.example()))
    >>> walk = [UnitMotion("Walking,Straight,Flat", 0.0, 6.0, ""),
    ...         UnitMotion("Walking,LeftTurn,Flat", 6.0, 7.5, "", 90.0),
    ...         UnitMotion("Walking,Straight,Flat", 7.5, 12.0, "")]
    >>> traj = TrajectoryMatcher(graph).predict(walk)
    >>> len(traj), traj.space[0], traj.space[-1]
    (37, 'R1', 'C')
    """

    def __init__(
        self,
        graph: StateGraph,
        config: MatchConfig | None = None,
        *,
        max_iter: int = 10,
        tol: float = 1e-3,
    ) -> None:
        self.graph = graph
        self.config = config
        self.max_iter = max_iter
        self.tol = tol

    def _model(self) -> MatchModel:
        if not hasattr(self, "_model_"):
            self._model_ = MatchModel(self.graph, self.config or MatchConfig())
        return self._model_

    def track(self, motions: Iterable[Any], log_prior: np.ndarray | None = None) -> OnlineTracker:
        """An :class:`OnlineTracker` fed with all of ``motions`` and flushed."""
        m = self._model()
        tr = OnlineTracker(self.graph, m.config, mu_s=getattr(self, "mu_s_", None), model=m)
        tr.reset(log_prior)
        tr.update(list(motions))
        tr.flush()
        return tr

    def predict(
        self, motions: Iterable[Any], log_prior: np.ndarray | None = None, hz: float = 3.0
    ) -> Trajectory:
        """The most likely trajectory of one motion sequence."""
        return self.track(motions, log_prior).trajectory(hz)

    def fit(
        self,
        sequences: Sequence[Sequence[Any]],
        log_priors: Sequence[np.ndarray | None] | None = None,
    ) -> TrajectoryMatcher:
        """Hard EM (Viterbi training, Eq. 8.12) of the walking speed mu_s within
        ``config.mu_s_bounds``: decode every sequence, re-estimate mu_s from the decoded
        walk edges (weighted least squares of Eq. 8.7), repeat until it settles."""
        cfg = self._model().config
        lo, hi = cfg.mu_s_bounds
        mu = cfg.mu_s
        self.mu_s_history_ = [mu]
        for _ in range(self.max_iter):
            self.mu_s_ = mu
            num = den = 0.0
            for i, seq in enumerate(sequences):
                prior = None if log_priors is None else log_priors[i]
                tr = self.track(seq, prior)
                states = tr.best_path()
                if states[0] < 0:
                    continue
                for o, s in zip(tr.observations_, states[1:], strict=True):
                    if o.kind != "walk":
                        continue
                    dt = o.duration_s * o.speed_factor
                    w = 1.0 / max(cfg.sigma_s * dt, cfg.sigma_d_min) ** 2
                    num += w * self.graph.length[s] * dt
                    den += w * dt * dt
            new = float(np.clip(num / den, lo, hi)) if den > 0 else mu
            self.mu_s_history_.append(new)
            converged = abs(new - mu) < self.tol
            mu = new
            if converged:
                break
        self.mu_s_ = mu
        self.n_iter_ = len(self.mu_s_history_) - 1
        return self

    def fit_heading(
        self,
        sequences: Sequence[Sequence[Any]],
        log_priors: Sequence[np.ndarray | None] | None = None,
        *,
        inlier_rad: float = np.pi / 4,
        widen: float = 1.5,
        min_sigma: float = np.radians(15),
    ) -> tuple[float, float]:
        """The building's heading offset and spread (beyond the thesis), by hard EM: decode
        every sequence without the heading, take the residuals of the walks' measured
        headings against their decoded edges, and their robust circular mean (residuals
        within ``inlier_rad`` of it, three passes) and spread (circular standard deviation
        of the inliers, times ``widen``, at least ``min_sigma``). Sets ``heading_offset_``
        and ``heading_sigma_`` and returns them (radians)."""
        cfg = self._model().config
        plain = TrajectoryMatcher(self.graph, cfg.with_(heading_sigma=None))
        plain._model_ = MatchModel(self.graph, plain.config or cfg)
        plain._model_._cache = self._model()._cache
        res: list[float] = []
        for i, seq in enumerate(sequences):
            tr = plain.track(seq, None if log_priors is None else log_priors[i])
            states = tr.best_path()
            for o, s in zip(tr.observations_, states[1:], strict=True):
                if o.kind == "walk" and np.isfinite(o.heading) and s >= 0:
                    res.append(o.heading - float(self.graph.heading[s]))
        z = np.exp(1j * np.asarray(res, float))
        z = z[np.isfinite(z)]
        if not len(z):
            raise ValueError("fit_heading: no walk with a measured heading was decoded")
        mean, inl = np.angle(z.mean()), z
        for _ in range(3):
            inl = z[np.abs(np.angle(z * np.exp(-1j * mean))) < inlier_rad]
            mean = np.angle(inl.mean()) if len(inl) else mean
        r = min(abs(inl.mean()), 1.0) if len(inl) else 0.0
        sd = np.sqrt(-2 * np.log(r)) if r > 0 else np.pi
        self.heading_offset_ = float(mean)
        self.heading_sigma_ = float(max(widen * sd, min_sigma))
        return self.heading_offset_, self.heading_sigma_

    def with_mu(self, mu_s: float) -> TrajectoryMatcher:
        out = TrajectoryMatcher(self.graph, self.config, max_iter=self.max_iter, tol=self.tol)
        out._model_ = self._model()
        out.mu_s_ = mu_s
        return out
