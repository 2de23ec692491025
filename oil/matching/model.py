"""The matching model (thesis §8.2.4-8.2.6): observations, transitions, emissions, priors.

A unit motion becomes an :class:`Observation` (§8.2.2: kind, duration, quantised turn,
vertical direction) after the §8.1 preconditioning (:func:`precondition`). The model
(:class:`MatchModel`) turns each observation into

- a sparse log-transition matrix (Eqs. 8.3-8.5 for horizontal motions, 8.10 for vertical
  ones), restricted to the destination states the observation can emit from, computed once
  per (kind, quantised turn) and cached;
- a log-emission vector over the states (Eqs. 8.6-8.11).

Every tunable is in :class:`MatchConfig`, with the thesis's values where it gives them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy import sparse

from oil.matching.decode import Transitions, prepare
from oil.matching.states import N_HEADINGS, StateGraph
from oil.motion.labels import Motion

__all__ = [
    "KINDS",
    "MatchConfig",
    "MatchModel",
    "Observation",
    "observations_from_motions",
    "precondition",
]

FT = 0.3048
KINDS = ("stationary", "turn", "door", "walk", "stair", "lift")
_TURN_RAD = {
    "LeftTurn": np.pi / 2,
    "RightTurn": -np.pi / 2,
    "LeftUTurn": np.pi,
    "RightUTurn": -np.pi,
}


@dataclass(frozen=True)
class MatchConfig:
    """All matcher parameters, validated; defaults are the thesis's where it states them,
    with the bends scored (``bend_sigma``, beyond the thesis); :meth:`thesis` is the
    thesis's model.

    Parameters
    ----------
    sigma_a : float
        Angle compatibility parameter of Eq. 8.3 (rad); the thesis gives no figure.
    mu_s, sigma_s : float
        Walking speed N(mu_s, sigma_s^2) of Eq. 8.7 (m/s); §8.2.6's "15 s, about 20 m"
        gives mu_s ~ 1.33 m/s.
    sigma_d_min : float
        Minimum spread of the projected walking distance, Eq. 8.8: 3 ft (0.91 m).
    alpha : float
        Door preference of Eq. 8.11 (alpha >> 1).
    max_walk_s : float
        Long walks are split into pieces of at most 15 s (§8.2.6).
    stair_s_per_floor, stair_sigma_floors : float
        Eq. 8.10's emission: floors climbed estimated from a stair transit's duration,
        Gaussian compatibility with the edge's floors.
    lift_overhead_s, lift_s_per_floor, lift_sigma_floors : float
        The same for lift rides (§8.2.5).
    spiral_mismatch : float
        Compatibility of a stair whose annotated spiral sense disagrees with the observed
        one (1 = ignore spiral sense).
    min_lift_s, min_stair_s : float
        §8.1 smoothness: shorter vertical motions are erroneous and treated as stationary
        (lift) or walking (stairs).
    running_factor : float
        A run covers this many times a walk's distance per second.
    mu_s_bounds : tuple of float
        The range hard-EM (§8.3.2) may move mu_s within.
    angle_cutoff : float
        Moves whose angle compatibility (Eq. 8.3) is below this are not stored (their mass
        goes to the dead-end state): a sparsity cut, 0 keeps every move.
    beam : float or None
        Online steps visit only the states within ``beam`` nats of the best Viterbi score
        or with filtered probability above exp(-beam) (None: every state, exact).

    The rest go beyond the thesis (measured in docs/matching.md; each off by default but
    ``bend_sigma``):

    heading_sigma : float or None
        Spread (rad) of an absolute walking heading (rotation vector or magnetometer,
        ``Observation.heading``) against the walk edge's direction; None: the heading is
        not used (the thesis: relative turns only).
    heading_offset : float
        The building's offset (rad) between the measured heading and the floor plan's
        frame (learned: :meth:`TrajectoryMatcher.fit_heading`).
    heading_outlier : float
        Weight of the uniform part of the heading emission (magnetic disturbances must
        not veto the motion).
    stride_m : float or None
        Prior stride (m per step): a walk with a step count (``Observation.steps``) covers
        ``steps * stride`` instead of Eq. 8.7's ``mu_s * duration``; None: durations.
    online_rate : bool
        Learn the user's stride (or walking speed, without step counts) online from the
        walks of the current Viterbi path, shrunk towards the prior.
    rate_prior_rel : float
        Relative spread of the prior stride / speed between users.
    rate_jitter : float
        Relative spread of one walk's stride / speed around the user's own.
    speed_grid : tuple of float or None
        The user's walking speed learned with the path (Eq. 8.12 over this grid of mu_s,
        m/s, within ``mu_s_bounds``): :class:`~oil.matching.user_speed.UserSpeedTracker`;
        None: one speed, ``mu_s``.
    speed_grid_sigma_s : float
        With ``speed_grid``: Eq. 8.8's sigma_s, the spread of one walk's speed around
        the user's own (m/s), in place of the population's ``sigma_s``.
    bend_sigma : float or None
        Score the turns inside a walk edge-state (an express edge through bends, built
        with a wider ``StateParams.tolerance_m``) as Eq. 8.3 does any turn against the
        walk's observed turn of 0: each inner turn beta by ``exp(-beta^2 / bend_sigma^2)``
        (rad; ``sigma_a`` is the thesis's figure); None: not scored (the thesis: express
        edges are straight within the tolerance). Default 1.0, for the default
        ``StateParams.tolerance_m`` of 2 m; a graph of straight express edges has no inner
        turns, so there it costs nothing.
    door_report : float or None
        Probability that a door the user passes is reported (a door-opening motion):
        a door node passed without one, inside a walk's edge-state or at its end, costs
        ``1 - door_report`` (Eq. 8.11 scores reported doors only). With Eq. 8.11's
        ``alpha`` as the likelihood ratio of a report at a door node against one
        elsewhere, a spurious report has probability ``door_report / alpha`` at any other
        node, and a node passed without a report costs ``1 - door_report / alpha``
        there; a reported door keeps the preference alpha. None: off (the thesis).

    Examples
    --------
    >>> cfg = MatchConfig()
    >>> cfg.sigma_d_min, cfg.heading_sigma is None, cfg.bend_sigma  # 3 ft, no heading, bends
    (0.9144000000000001, True, 1.0)
    >>> MatchConfig.thesis().bend_sigma is None  # the thesis's model
    True
    >>> cfg.with_(heading_sigma=0.4, stride_m=0.7).stride_m
    0.7
    """

    sigma_a: float = 0.7
    mu_s: float = 1.33
    sigma_s: float = 0.3
    sigma_d_min: float = 3 * FT
    alpha: float = 20.0
    max_walk_s: float = 15.0
    stair_s_per_floor: float = 11.0
    stair_sigma_floors: float = 0.5
    lift_overhead_s: float = 2.0
    lift_s_per_floor: float = 2.8
    lift_sigma_floors: float = 0.6
    spiral_mismatch: float = 0.2
    min_lift_s: float = 4.0
    min_stair_s: float = 2.0
    running_factor: float = 2.0
    mu_s_bounds: tuple[float, float] = (0.8, 1.8)
    angle_cutoff: float = 1e-8
    beam: float | None = 60.0
    heading_sigma: float | None = None
    heading_offset: float = 0.0
    heading_outlier: float = 0.1
    stride_m: float | None = None
    online_rate: bool = False
    rate_prior_rel: float = 0.15
    rate_jitter: float = 0.08
    speed_grid: tuple[float, ...] | None = None
    speed_grid_sigma_s: float = 0.12
    bend_sigma: float | None = 1.0
    door_report: float | None = None

    def __post_init__(self) -> None:
        positive = (
            "sigma_a",
            "mu_s",
            "sigma_s",
            "sigma_d_min",
            "max_walk_s",
            "stair_s_per_floor",
            "stair_sigma_floors",
            "lift_s_per_floor",
            "lift_sigma_floors",
            "running_factor",
            "speed_grid_sigma_s",
        )
        bad = [k for k in positive if not getattr(self, k) > 0]
        if bad:
            raise ValueError(f"MatchConfig: must be > 0: {', '.join(bad)}")
        if self.alpha < 1:
            raise ValueError("MatchConfig: alpha must be >= 1 (a preference for doors)")
        if self.beam is not None and not self.beam > 0:
            raise ValueError("MatchConfig: beam must be > 0 or None")
        if not 0 <= self.angle_cutoff < 1:
            raise ValueError("MatchConfig: angle_cutoff must be in [0, 1)")
        if not 0 < self.spiral_mismatch <= 1:
            raise ValueError("MatchConfig: spiral_mismatch must be in (0, 1]")
        for k in ("heading_sigma", "bend_sigma", "stride_m"):
            v = getattr(self, k)
            if v is not None and not v > 0:
                raise ValueError(f"MatchConfig: {k} must be > 0 or None")
        self._check_probabilities()
        if not (self.rate_prior_rel > 0 and self.rate_jitter > 0):
            raise ValueError("MatchConfig: rate_prior_rel and rate_jitter must be > 0")
        lo, hi = self.mu_s_bounds
        if not 0 < lo <= self.mu_s <= hi:
            raise ValueError("MatchConfig: need 0 < mu_s_bounds[0] <= mu_s <= mu_s_bounds[1]")
        if self.speed_grid is not None and not all(lo <= v <= hi for v in self.speed_grid):
            raise ValueError("MatchConfig: speed_grid must lie within mu_s_bounds")

    def _check_probabilities(self) -> None:
        if self.door_report is not None and not 0 < self.door_report < 1:
            raise ValueError("MatchConfig: door_report must be in (0, 1) or None")
        if not 0 < self.heading_outlier < 1:
            raise ValueError("MatchConfig: heading_outlier must be in (0, 1)")

    def with_(self, **kw: Any) -> MatchConfig:
        return replace(self, **kw)

    @classmethod
    def thesis(cls, **kw: Any) -> MatchConfig:
        """The thesis's model (ch. 8): the defaults without the bend scoring and the
        unreported doors, with ``kw`` on top; its state graph is ``StateParams.thesis()``'s.

        Parameters
        ----------
        **kw
            Fields to set besides (e.g. ``heading_sigma``).

        Returns
        -------
        MatchConfig
            ``bend_sigma`` and ``door_report`` None, the rest the defaults or ``kw``.

        Examples
        --------
        >>> MatchConfig.thesis().bend_sigma is None, MatchConfig.thesis(alpha=30.0).alpha
        (True, 30.0)
        """
        return cls(**{"bend_sigma": None, "door_report": None, **kw})


@dataclass(frozen=True)
class Observation:
    """One preconditioned unit motion (§8.2.2).

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    start_s, end_s : float
        The motion's interval (s).
    turn_q : int, default=0
        The turn quantised to multiples of pi/4, as an integer in -3..4 (turns only).
    vdir : int, default=0
        +1 up, -1 down (vertical only).
    spiral : int, default=0
        +1 counter-clockwise, -1 clockwise, 0 straight/unknown (stairs).
    speed_factor : float, default=1.0
        Distance per second relative to walking (running).
    label : str, default=""
        The motion labeller's label it came from.
    heading : float, default=nan
        Measured absolute walking direction (rad, counter-clockwise from x, before the
        building offset; NaN: none).
    steps : float, default=nan
        Step count of a walk (NaN: none).

    Examples
    --------
    >>> o = Observation("turn", 3.0, 4.5, turn_q=2)  # a left turn of 90 degrees
    >>> o.duration_s, o.kind
    (1.5, 'turn')
    >>> Observation("jump", 0.0, 1.0)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: observation kind 'jump' not in ('stationary', 'turn', ...)
    """

    kind: str
    start_s: float
    end_s: float
    turn_q: int = 0
    vdir: int = 0
    spiral: int = 0
    speed_factor: float = 1.0
    label: str = ""
    heading: float = float("nan")
    steps: float = float("nan")

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"observation kind {self.kind!r} not in {KINDS}")

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


def quantise_turn(rad: float) -> int:
    """A turn angle as a multiple of pi/4 in -3..4 (§8.2.4: "quantized to a multiple").

    Parameters
    ----------
    rad : float
        The turn angle in radians, positive to the left.

    Returns
    -------
    int
        The nearest multiple of pi/4, wrapped to -3..4 (4: a U-turn).

    Examples
    --------
    >>> quantise_turn(np.pi / 2), quantise_turn(-np.pi / 4), quantise_turn(np.pi)
    (2, -1, 4)
    """
    q = int(np.round(rad / (np.pi / 4)))
    return ((q + 3) % 8) - 3


def _classify(label: str, yaw_deg: float | None) -> tuple[str, int, int, float]:
    """(kind, turn_q, vdir, speed factor) of one motion label."""
    m = Motion.parse(label)
    if m.auxiliary == "DoorOpen":
        return "door", 0, 0, 1.0
    if m.auxiliary is not None:  # ButtonPress: stationary (§8.2.2 removes it)
        return "stationary", 0, 0, 1.0
    if m.vertical in ("ElevatorUp", "ElevatorDown"):
        return "lift", 0, 1 if m.vertical == "ElevatorUp" else -1, 1.0
    if m.vertical in ("StairUp", "StairDown"):
        return "stair", 0, 1 if m.vertical == "StairUp" else -1, 1.0
    if m.lateral is not None and m.lateral != "Straight":  # set unless auxiliary
        rad = np.radians(yaw_deg) if yaw_deg is not None else _TURN_RAD[m.lateral]
        q = quantise_turn(rad)
        if q == 0:  # a weak turn while walking stays a walk
            return ("walk" if m.principal in ("Walking", "Running") else "stationary"), 0, 0, 1.0
        return "turn", q, 0, 1.0
    if m.principal == "Walking":
        return "walk", 0, 0, 1.0
    if m.principal == "Running":
        return "walk", 0, 0, -1.0  # marker: running, resolved by the config
    return "stationary", 0, 0, 1.0


def observations_from_motions(
    motions: Sequence[Any], cfg: MatchConfig | None = None
) -> list[Observation]:
    """Unit motions (``oil.motion.segmentation.UnitMotion`` or anything with ``label``,
    ``start_s``, ``end_s`` and optionally ``yaw_change_deg``, ``heading_deg`` and
    ``steps``) -> raw observations.

    Parameters
    ----------
    motions : sequence of UnitMotion-like
        The segmented motions in time order.
    cfg : MatchConfig, optional
        Supplies ``running_factor`` (a run's speed factor); default ``MatchConfig()``.

    Returns
    -------
    list of Observation
        One observation per motion (kind, times, quantised turn, vertical direction,
        spiral sense, speed factor, heading in rad and steps for walks), before
        :func:`precondition`.

    Examples
    --------
    >>> from oil.motion.segmentation import UnitMotion
    >>> [o.kind for o in observations_from_motions(
    ...     [UnitMotion("Walking,Straight,Flat", 0.0, 5.0, ""),
    ...      UnitMotion("Walking,LeftTurn,Flat", 5.0, 6.5, "", 80.0)])]
    ['walk', 'turn']
    """
    cfg = cfg or MatchConfig()
    out = []
    for m in motions:
        yaw = getattr(m, "yaw_change_deg", None)
        kind, q, vdir, sf = _classify(m.label, yaw)
        spiral = 0
        if kind == "stair" and yaw is not None and abs(yaw) > 90:
            spiral = 1 if yaw > 0 else -1
        sf = cfg.running_factor if sf < 0 else sf
        head = getattr(m, "heading_deg", None)
        steps = getattr(m, "steps", None)
        out.append(
            Observation(
                kind,
                float(m.start_s),
                float(m.end_s),
                q,
                vdir,
                spiral,
                sf,
                m.label,
                float(np.radians(head)) if head is not None and kind == "walk" else np.nan,
                float(steps) if steps is not None and kind == "walk" else np.nan,
            )
        )
    return out


def _merge_runs(obs: list[Observation]) -> list[Observation]:
    """Join consecutive stationary motions, and consecutive vertical motions of one kind
    and direction (a flight of stairs summarised as one transit, §8.2.5)."""
    out: list[Observation] = []
    for o in obs:
        prev = out[-1] if out else None
        same_vertical = (
            prev is not None
            and o.kind in ("stair", "lift")
            and prev.kind == o.kind
            and prev.vdir == o.vdir
        )
        if prev is not None and o.kind == "stationary" and prev.kind == "stationary":
            out[-1] = replace(prev, end_s=o.end_s)
        elif same_vertical and prev is not None:
            out[-1] = replace(prev, end_s=o.end_s, spiral=prev.spiral or o.spiral)
        else:
            out.append(o)
    return out


def precondition(obs: Sequence[Observation], cfg: MatchConfig | None = None) -> list[Observation]:
    """§8.1 preconditioning of raw observations.

    Smoothness: lift rides shorter than ``min_lift_s`` become stationary, stair transits
    shorter than ``min_stair_s`` walks; continuity/monotonicity: consecutive stationary
    motions are one, a flight of stairs (stair motions of one direction, with the turns
    on its landings) is one abstract stair transit whose spiral sense is the landing turns'
    direction (§8.2.5); walks longer than ``max_walk_s`` are split into equal pieces
    (§8.2.6).

    Parameters
    ----------
    obs : sequence of Observation
        Raw observations, in time order.
    cfg : MatchConfig or None, default=None
        Thresholds ``min_lift_s``, ``min_stair_s`` and ``max_walk_s`` (None: the defaults).

    Returns
    -------
    list of Observation
        The preconditioned observations (a walk's step count shared among its pieces).

    Examples
    --------
    >>> obs = [Observation("stationary", 0, 2), Observation("stationary", 2, 5),
    ...        Observation("stair", 5, 10, vdir=1), Observation("turn", 10, 11, turn_q=2),
    ...        Observation("stair", 11, 16, vdir=1), Observation("walk", 16, 46)]
    >>> [(o.kind, o.start_s, o.end_s, o.spiral) for o in precondition(obs)]
    [('stationary', 0, 5, 0), ('stair', 5, 16, 1), ('walk', 16.0, 31.0, 0), ('walk', 31.0, 46.0, 0)]
    """
    cfg = cfg or MatchConfig()
    # turns inside a flight (between stair motions of one direction) give its spiral sense
    merged: list[Observation] = []
    for k, o in enumerate(obs):
        if (
            o.kind == "turn"
            and merged
            and merged[-1].kind == "stair"
            and k + 1 < len(obs)
            and obs[k + 1].kind == "stair"
            and obs[k + 1].vdir == merged[-1].vdir
        ):
            merged[-1] = replace(merged[-1], end_s=o.end_s, spiral=int(np.sign(o.turn_q)))
            continue
        merged.append(o)
    fixed: list[Observation] = []
    for o in _merge_runs(merged):
        if o.kind == "lift" and o.duration_s < cfg.min_lift_s:
            o = replace(o, kind="stationary", vdir=0)
        elif o.kind == "stair" and o.duration_s < cfg.min_stair_s:
            o = replace(o, kind="walk", vdir=0)
        fixed.append(o)
    out = []
    for o in _merge_runs(fixed):
        if o.kind == "walk" and o.duration_s > cfg.max_walk_s:
            pieces = int(np.ceil(o.duration_s / cfg.max_walk_s - 1e-9))
            b = np.linspace(o.start_s, o.end_s, pieces + 1)
            steps = o.steps / pieces  # NaN stays NaN
            out += [
                replace(o, start_s=float(b[i]), end_s=float(b[i + 1]), steps=steps)
                for i in range(pieces)
            ]
        else:
            out.append(o)
    return out


# ---- the model ------------------------------------------------------------------------


@dataclass(eq=False)
class MatchModel:
    """Transitions and emissions over a state graph for a configuration (§8.2.4-8.2.6).

    Transition matrices are built once per (kind class, quantised turn) and cached.

    Parameters
    ----------
    graph : StateGraph
        The states (route nodes with headings, edges) to match over.
    config : MatchConfig
        The matcher's parameters (default ``MatchConfig()``).

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> from oil.routes.build import build_route_network
    >>> from oil.matching.states import build_state_graph
    >>> model = MatchModel(build_state_graph(build_route_network(Building.example())))
    >>> model.n_states == model.graph.n_states
    True
    >>> walk = Observation("walk", 0.0, 3.0)
    >>> model.transitions(walk).n == model.n_states
    True
    >>> bool(model.walk_states[model.transitions(walk).dest].all())  # walks end on edges
    True
    """

    graph: StateGraph
    config: MatchConfig = field(default_factory=MatchConfig)

    def __post_init__(self) -> None:
        g = self.graph
        self._cache: dict[tuple[Any, ...], Transitions] = {}
        self._zeta = max(g.zeta, 1)
        self._eta = max(g.eta, 1)
        self.node_states = ~g.is_edge
        self.walk_states = g.is_edge & np.isin(g.vkind, ("", "dual"))
        self._stair = g.is_edge & np.isin(g.vkind, ("stair", "dual"))
        self._lift = g.is_edge & (g.vkind == "elevator")
        self._vertical_dst = np.isin(g.vkind[g.move_dst], ("stair", "elevator", "dual"))
        self._fixed_emis: dict[tuple[str, str], np.ndarray] = {}  # node, door: read-only
        self._vertical_cache: dict[tuple[str, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        # the walk states' span (edge-states are contiguous, a few stair and lift edges
        # among them): the walk emission as whole-slice operations, holes set afterwards
        walk_idx = np.flatnonzero(self.walk_states)
        lo = int(walk_idx[0]) if len(walk_idx) else 0
        hi = int(walk_idx[-1]) + 1 if len(walk_idx) else 0
        self._walk_span = slice(lo, hi)
        self._walk_span_len = g.length[lo:hi].astype(float)
        self._walk_holes = np.flatnonzero(~self.walk_states[lo:hi])
        # the walk emission's terms that do not depend on the motion (bends, doors passed
        # without a report), summed over the span, as the lengths; None: none
        self._walk_static: np.ndarray | None = None
        if self.config.bend_sigma is not None or self.config.door_report is not None:
            self._walk_static = np.zeros(hi - lo)
            if self.config.bend_sigma is not None:
                self._walk_static[walk_idx - lo] += self._bend_term(walk_idx)
            if self.config.door_report is not None:
                self._walk_static[walk_idx - lo] += self._unreported_term(walk_idx)

    def _door_logs(self) -> tuple[float, float]:
        """(log(1 - p_report), log(1 - p_spurious)): a door node and any other node passed
        without a door-opening motion, p_spurious = p_report / alpha (``door_report``)."""
        p = float(self.config.door_report or 0.0)
        return float(np.log1p(-p)), float(np.log1p(-p / self.config.alpha))

    def _unreported_term(self, walk_idx: np.ndarray) -> np.ndarray:
        """log of the inner nodes a walk edge-state passes without a door report
        (``door_report``); its end node is scored by the next motion (:meth:`log_emission`,
        ``after_walk``), its start node was the previous motion's end."""
        g = self.graph
        ptr = np.asarray(g.path_ptr)
        owner = np.repeat(np.arange(len(ptr) - 1), np.diff(ptr))
        passed = np.ones(len(owner), bool)
        ends = np.diff(ptr) > 0
        passed[ptr[:-1][ends]] = False  # each path's start node ...
        passed[ptr[1:][ends] - 1] = False  # ... and its end node
        door_node = g.door[: N_HEADINGS * g.n_nodes : N_HEADINGS]
        log_door, log_other = self._door_logs()
        w = np.where(door_node[g.path_nodes], log_door, log_other)
        term = np.bincount(owner[passed], weights=w[passed], minlength=len(ptr) - 1)
        return term[walk_idx - N_HEADINGS * g.n_nodes]

    def _bend_term(self, walk_idx: np.ndarray) -> np.ndarray:
        """log of Eq. 8.3's compatibility of the turns inside each walk edge-state with
        the walk's observed turn of 0 (``bend_sigma``; beyond the thesis)."""
        g = self.graph
        sig = float(self.config.bend_sigma or 1.0)
        ptr = np.asarray(g.path_ptr)
        owner = np.repeat(np.arange(len(ptr) - 1), np.diff(ptr))  # edge-state of each entry
        pts = g.node_xy[g.path_nodes]
        d = np.diff(pts, axis=0)  # segment i joins entries i and i + 1
        heading = np.arctan2(d[:, 1], d[:, 0])
        beta = np.angle(np.exp(1j * np.diff(heading)))  # turn at entry i + 1
        same = owner[1:] == owner[:-1]
        inner = same[:-1] & same[1:]  # both segments inside one edge-state's path
        sq = np.bincount(owner[1:-1][inner], weights=beta[inner] ** 2, minlength=len(ptr) - 1)
        return -sq[walk_idx - N_HEADINGS * g.n_nodes] / sig**2

    @property
    def n_states(self) -> int:
        return self.graph.n_states

    def with_config(self, config: MatchConfig) -> MatchModel:
        """A model with another configuration; transition caches are kept when the
        transition parameters (sigma_a) are unchanged."""
        other = MatchModel(self.graph, config)
        if (config.sigma_a, config.angle_cutoff) == (self.config.sigma_a, self.config.angle_cutoff):
            other._cache = self._cache
        return other

    # -- transitions (Eqs. 8.3-8.5, 8.10)
    def _dest_mask(self, kind: str, vdir: int) -> np.ndarray:
        g = self.graph
        if kind in ("stationary", "turn", "door"):
            return self.node_states
        if kind == "walk":
            return self.walk_states
        if kind == "stair":
            return self._stair & ((np.sign(g.floor_diff) == vdir) | (g.vkind == "dual"))
        return self._lift & (np.sign(g.floor_diff) == vdir)

    def transitions(self, obs: Observation) -> Transitions:
        """The prepared log-transition matrix into the states ``obs`` can emit from."""
        key = (obs.kind if obs.kind in ("walk", "stair", "lift") else "node", obs.turn_q, obs.vdir)
        tr = self._cache.get(key)
        if tr is None:
            tr = self._cache[key] = self._build_transitions(obs.kind, obs.turn_q, obs.vdir)
        return tr

    def precompute(self) -> MatchModel:
        """Build every cached transition matrix now (8 turns, walks, stairs and lifts up and
        down) with its derived forms, so that no online update pays for one."""
        for q in range(-3, 5):
            self.transitions(Observation("turn", 0.0, 0.0, turn_q=q)).warm()
        self.transitions(Observation("walk", 0.0, 0.0)).warm()
        for kind in ("stair", "lift"):
            for v in (1, -1):
                self.transitions(Observation(kind, 0.0, 0.0, vdir=v)).warm()
        return self

    @property
    def transition_bytes(self) -> int:
        """Bytes held by the cached transition matrices."""
        return sum(t.nbytes for t in self._cache.values())

    def _build_transitions(self, kind: str, turn_q: int, vdir: int) -> Transitions:
        g = self.graph
        keep = self._dest_mask(kind, vdir)[g.move_dst]
        src, dst = g.move_src[keep], g.move_dst[keep]
        if kind in ("stair", "lift"):  # Eq. 8.10: direction-matched moves, 1/eta each
            logp = np.full(len(src), -np.log(self._eta))
        else:  # Eqs. 8.3-8.4: 1/zeta discounted by the angle compatibility
            psi_c = turn_q * (np.pi / 4)
            diff = np.angle(np.exp(1j * (psi_c - g.move_psi[keep])))
            diff = np.where(np.isnan(diff), 0.0, diff)  # no heading defined: no constraint
            log_f = -(diff**2) / self.config.sigma_a**2
            if self.config.angle_cutoff > 0:
                kept = log_f >= np.log(self.config.angle_cutoff)
                src, dst, log_f = src[kept], dst[kept], log_f[kept]
            logp = -np.log(self._zeta) + log_f
        n = g.n_states
        # rows sum to nu <= 1 (Eq. 8.5); the rest is the dead-end state's, left implicit
        m = sparse.csr_matrix((logp, (src, dst)), shape=(n, n))
        return prepare(m, grouped=N_HEADINGS * g.n_nodes)  # node-states: numpy's block step

    # -- emissions (Eqs. 8.6-8.11)
    def walk_units(self, obs: Observation) -> tuple[float, bool]:
        """(units, by_steps) of a walk: its step count if ``stride_m`` is set and it has
        one, else its running-adjusted duration (s)."""
        if self.config.stride_m is not None and np.isfinite(obs.steps):
            return float(obs.steps), True
        return obs.duration_s * obs.speed_factor, False

    def prior_rate(self, by_steps: bool) -> float:
        """The prior stride (by steps) or walking speed (by durations)."""
        return (
            float(self.config.stride_m) if by_steps and self.config.stride_m else self.config.mu_s
        )

    def _walk_distance(
        self, obs: Observation, mu_s: float | None, rate: tuple[float, float] | None
    ) -> tuple[float, float]:
        """Expected walking distance and its spread (Eqs. 8.7-8.8, or steps x stride)."""
        c = self.config
        units, by_steps = self.walk_units(obs)
        if rate is not None:  # a learned rate (mean, variance) per unit
            r, var = rate
            sd = np.sqrt((c.rate_jitter * r) ** 2 + var) * units
            return r * units, max(float(sd), c.sigma_d_min)
        if by_steps:
            r = self.prior_rate(True)
            sd = np.hypot(c.rate_jitter, c.rate_prior_rel) * r * units
            return r * units, max(float(sd), c.sigma_d_min)
        mu = (c.mu_s if mu_s is None else mu_s) * obs.speed_factor  # Eq. 8.7
        dt = obs.duration_s
        return mu * dt, max(c.sigma_s * obs.speed_factor * dt, c.sigma_d_min)  # Eq. 8.8

    def _heading_term(self, obs: Observation, m: np.ndarray | slice) -> np.ndarray | float:
        """log of the absolute-heading compatibility on the walk states ``m``: a wrapped
        Gaussian of spread ``heading_sigma`` mixed with a uniform part (beyond the thesis)."""
        c = self.config
        if c.heading_sigma is None or not np.isfinite(obs.heading):
            return 0.0
        # the wrapped difference by remainder, then in place: an N-array pass per step
        d = np.remainder(obs.heading - c.heading_offset + np.pi - self.graph.heading[m], 2 * np.pi)
        d -= np.pi
        d *= d
        d *= -1.0 / (2 * c.heading_sigma**2)
        np.exp(d, out=d)
        d *= 1 - c.heading_outlier
        d += c.heading_outlier
        np.log(d, out=d)
        d[np.isnan(d)] = 0.0  # states without a heading
        return d

    def log_emission(
        self,
        obs: Observation,
        mu_s: float | None = None,
        *,
        rate: tuple[float, float] | None = None,
        dtype: type[np.floating[Any]] = np.float64,
        after_walk: bool = False,
    ) -> np.ndarray:
        """log p(z_t | x_t) up to a constant, (N,); -inf where impossible. ``rate``: a
        learned (stride or speed, variance) for walks (``MatchConfig.online_rate``). The
        stationary, turn and door emissions do not depend on the motion's figures: one
        read-only array each, computed once. ``dtype``: of the array (numpy's float32
        online step asks for float32: the float64 values rounded, without an N-array of
        float64 first). ``after_walk``: the previous motion was a walk, so a stationary
        motion or a turn says that the node the walk ended at was passed without a door
        report (``door_report``; a door opening there keeps Eq. 8.11)."""
        c = self.config
        g = self.graph
        if obs.kind in ("stationary", "turn", "door"):
            kind = "door" if obs.kind == "door" else "node"
            if kind == "node" and after_walk and c.door_report is not None:
                kind = "node_after_walk"
            key = (kind, np.dtype(dtype).str)
            out = self._fixed_emis.get(key)
            if out is None:
                out = np.full(g.n_states, -np.inf)
                out[self.node_states] = 0.0  # Eq. 8.6
                if kind == "door":  # Eq. 8.11
                    out[self.node_states & g.door] = np.log(c.alpha)
                elif kind == "node_after_walk":  # the walk's end, not reported
                    log_door, log_other = self._door_logs()
                    out[self.node_states & g.door] = log_door - log_other
                out = out.astype(dtype)
                out.flags.writeable = False
                self._fixed_emis[key] = out
            return out
        out = np.full(g.n_states, -np.inf, dtype)
        if obs.kind == "walk":  # Eqs. 8.7-8.9: -(length - d)^2 / (2 sigma_d^2), in place
            d_hat, sigma_d = self._walk_distance(obs, mu_s, rate)
            span = out[self._walk_span] if out.dtype == np.float64 else None
            val = np.subtract(self._walk_span_len, d_hat, out=span)
            np.multiply(val, val, out=val)
            val /= -(2 * sigma_d**2)
            head = self._heading_term(obs, self._walk_span)
            if not isinstance(head, float):
                val += head
            if self._walk_static is not None:
                val += self._walk_static
            if span is None:
                out[self._walk_span] = val
            out[self._walk_span][self._walk_holes] = -np.inf
        else:  # vertical: floors from duration, Gaussian compatibility (§8.2.5)
            m, floors, spiral = self._vertical(obs.kind, obs.vdir)
            if obs.kind == "lift":
                n_est = (obs.duration_s - c.lift_overhead_s) / c.lift_s_per_floor
                sig = c.lift_sigma_floors
            else:
                n_est = obs.duration_s / c.stair_s_per_floor
                sig = c.stair_sigma_floors
            val = -((floors - n_est) ** 2) / (2 * sig**2)
            if obs.kind == "stair" and obs.spiral != 0:
                clash = (spiral != 0) & (spiral != obs.spiral)
                val[clash] += np.log(c.spiral_mismatch)
            out[m] = val
        return out

    def _vertical(self, kind: str, vdir: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The states a stair or lift motion can emit from (indices), their floors crossed
        (0.5 for a half-stair) and spiral senses, computed once per (kind, direction)."""
        key = (kind, vdir)
        got = self._vertical_cache.get(key)
        if got is None:
            g = self.graph
            m = np.flatnonzero(self._dest_mask(kind, vdir))
            floors = np.abs(g.floor_diff[m]).astype(float)
            floors[g.vkind[m] == "dual"] = 0.5
            got = self._vertical_cache[key] = (m, floors, g.spiral[m])
        return got

    # -- priors (§8.2.1, §8.4.5)
    def prior(
        self,
        *,
        floor: str | None = None,
        start_node: int | None = None,
        start_xy: tuple[float, float] | None = None,
        radius_m: float = 3.0,
        state_probs: np.ndarray | None = None,
        space_probs: dict[str, float] | None = None,
    ) -> np.ndarray:
        """log p(x_0) over the states: uniform (no argument), uniform on a known floor, at a
        known start (a node, or within ``radius_m`` of a point on ``floor``), or an external
        posterior — over states, or over spaces (e.g. the WiFi localizer's), spread evenly
        over each space's states. Only node-states start (the user is at a point)."""
        g = self.graph
        w = self.node_states.astype(float)
        if floor is not None:
            w = w * (g.floor == floor)
        if start_node is not None:
            w = w * (g.node == start_node)
        if start_xy is not None:
            d = np.hypot(*(g.state_xy() - np.asarray(start_xy, float)).T)
            w = w * (d <= radius_m)
        if state_probs is not None:
            w = w * np.asarray(state_probs, float)
        if space_probs is not None:
            sp = np.array([space_probs.get(s, 0.0) for s in g.space.tolist()])
            per = dict(zip(*np.unique(g.space[w > 0], return_counts=True), strict=True))
            cnt = np.array([per.get(s, 1) for s in g.space.tolist()], float)
            w = w * sp / cnt
        total = w.sum()
        if total <= 0:
            raise ValueError("prior: no state is compatible with the given start information")
        with np.errstate(divide="ignore"):
            return np.log(w / total)
