"""Evaluation 5(a): the trajectory matcher on generated buildings, motion only (thesis §8.4).

Walks of about two minutes on the route network of a generated four-floor office building:
a start node, then shortest paths to random destinations (monotonicity, §8.1), at least two
thirds of the walks with a vertical transition (stairs or lift). Each walk becomes a motion
sequence with realistic errors — the user's own walking speed and its variation per walk
segment, segmentation jitter of the motion boundaries, noisy turn angles (weak turns
missed), missed and spurious door openings, stair flights reported as flight + landing turn
+ flight — and a ground-truth trajectory at 3 Hz.

The error is the thesis's trajectory error (§8.4.2): at time t, the estimate made from the
motions completed by t, compared frame by frame (3 Hz) with the truth up to then, and the
median of those pointwise errors. Pointwise error is 3-D: horizontal distance and the
floors' height difference.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from oil.matching.model import MatchConfig, MatchModel
from oil.matching.states import StateGraph, build_state_graph
from oil.matching.user_speed import make_tracker
from oil.motion.segmentation import UnitMotion
from oil.routes.network import RouteNetwork

if TYPE_CHECKING:
    from oil.floorplan.model import Building
    from oil.matching.model import Observation
    from oil.matching.room_wifi import RoomWiFi
    from oil.motion.labeller import MotionLabeller
    from oil.sim.rf import RFModel
    from oil.sim.walk_wifi import RoomBinds

#: Single-source shortest paths from a node: (distances, predecessors), as scipy's dijkstra.
DistFn = Callable[[int], tuple[np.ndarray, np.ndarray]]

__all__ = [
    "SimConfig",
    "SimMotion",
    "SimWalk",
    "WiFiSimConfig",
    "evaluate",
    "heading_offset",
    "run_walk",
    "simulate_walk",
    "simulate_walks",
    "split_turns",
    "summarise",
    "thesis_summary",
    "wifi_fusion",
]

FLOOR_H = 3.5


@dataclass(frozen=True)
class SimConfig:
    """Simulated user and motion-labeller errors.

    Parameters
    ----------
    duration_s : float, default=135.0
        Length of a walk (s).
    speed_range : tuple of float, default=(1.1, 1.5)
        Range of each user's own mean walking speed (m/s).
    speed_jitter : float, default=0.08
        Relative speed variation per walk segment.
    boundary_jitter_s : float, default=0.3
        Segmentation error of the motion boundaries (s).
    turn_threshold_deg : float, default=35.0
        Smaller heading changes are walked through (no turn reported).
    turn_noise_deg : float, default=15.0
        Noise of a reported turn angle.
    weak_turn_miss : float, default=0.5
        Probability that a turn under 60 degrees is missed.
    door_detect : float, default=0.6
        Probability that a door passed is reported as opened.
    false_door : float, default=0.02
        Per node passed, the probability of a spurious door opening.
    stop_prob : float, default=0.04
        Per node passed, the probability of a stop (Standing).
    lift_weight_m : float, default=25.0
        Route cost of a lift ride (m of walking), so one floor is taken by the stairs.
    lift_user_share : float, default=0.5
        Share of users who prefer lifts (for them a ride costs 2 m of walking).
    vertical_share : float, default=0.75
        Share of the walks with a vertical transition.
    cadence_range : tuple of float, default=(1.75, 2.05)
        Range of each user's step frequency (steps/s): stride = speed / cadence.
    stride_jitter : float, default=0.03
        Relative stride variation per walk, besides half of the speed variation.
    step_count_sd : float, default=1.0
        Steps miscounted per walk (standard deviation).
    heading_device_sd_deg : float, default=8.0
        Per walk, the phone's heading error as it is held.
    heading_noise_deg : float, default=10.0
        Heading noise per walk segment.
    heading_disturbed : float, default=0.15
        Per walk segment, the probability of a magnetic disturbance ...
    heading_disturbed_deg : float, default=45.0
        ... of this spread.

    The sensor channels (cadence and after) draw from their own random stream: changing
    them leaves the walks the same.

    Examples
    --------
    >>> cfg = SimConfig(duration_s=60.0)
    >>> cfg.duration_s, cfg.vertical_share
    (60.0, 0.75)
    """

    duration_s: float = 135.0
    speed_range: tuple[float, float] = (1.1, 1.5)  # each user's own mean speed (m/s)
    speed_jitter: float = 0.08  # relative speed variation per walk segment
    boundary_jitter_s: float = 0.3  # segmentation error of motion boundaries
    turn_threshold_deg: float = 35.0  # smaller heading changes are walked through
    turn_noise_deg: float = 15.0
    weak_turn_miss: float = 0.5  # turns under 60 degrees missed with this probability
    door_detect: float = 0.6  # a door passed is reported as opened
    false_door: float = 0.02  # per node passed, a spurious door opening
    stop_prob: float = 0.04  # per node passed, a stop (Standing)
    lift_weight_m: float = 25.0  # route cost of a lift ride (prefers stairs for one floor)
    lift_user_share: float = 0.5  # users who prefer lifts (a ride costs 2 m of walking)
    vertical_share: float = 0.75
    # sensors beyond the thesis's motions (their own random stream: the walks stay the same)
    cadence_range: tuple[float, float] = (1.75, 2.05)  # steps/s per user: stride = v / f
    stride_jitter: float = 0.03  # per walk, besides half of the speed variation
    step_count_sd: float = 1.0  # steps miscounted per walk
    heading_device_sd_deg: float = 8.0  # per walk: the phone's heading error as held
    heading_noise_deg: float = 10.0  # per walk segment
    heading_disturbed: float = 0.15  # per walk segment: a magnetic disturbance ...
    heading_disturbed_deg: float = 45.0  # ... of this spread


@dataclass(frozen=True)
class SimMotion(UnitMotion):
    """A unit motion with what a phone's sensors add: the walk's mean heading from the
    rotation vector (degrees, counter-clockwise from the magnetic frame's x; None: none)
    and its step count (None: none).

    The thesis's matcher uses the motion labels alone; the extra channels let the
    absolute-heading and step-length options of :class:`~oil.matching.model.MatchConfig`
    be measured on the same walks.

    Parameters
    ----------
    label, start_s, end_s, direction, yaw_change_deg
        As for :class:`~oil.motion.segmentation.UnitMotion`.
    heading_deg : float or None, default=None
        The walk's mean heading (degrees), in the phone's magnetic frame.
    steps : float or None, default=None
        The steps counted during the motion.

    Examples
    --------
    >>> m = SimMotion("Walking,Straight,Flat", 0.0, 4.0, "", None, 90.0, 7.0)
    >>> m.heading_deg, m.steps, isinstance(m, UnitMotion)
    (90.0, 7.0, True)
    """

    heading_deg: float | None = None
    steps: float | None = None


@dataclass
class SimWalk:
    """One simulated walk (:func:`simulate_walk`): the observed motions and the truth.

    ``truth_t`` (s), ``truth_xy`` (m) and ``truth_level`` sample the true trajectory;
    ``salient`` gives the times of the turns, vertical transitions and doors; ``segments``
    the true motions ``(label, duration, parameters)`` for the IMU simulator.

    Parameters
    ----------
    motions : list of UnitMotion
        The motions the matcher observes (with the simulated labeller errors).
    truth_t : ndarray, shape (n,)
        Times of the true trajectory's samples (s, 3 Hz).
    truth_xy : ndarray, shape (n, 2)
        True positions (m).
    truth_level : ndarray, shape (n,)
        True floor level.
    salient : dict of str to list of float, default={}
        Times of the salient events by kind (turns, vertical transitions, doors).
    start_floor : str, default=""
        The floor the walk starts on.
    vertical : bool, default=False
        Whether the walk changes floor.
    segments : list of (str, float, dict), default=[]
        The true motions for the IMU simulator.

    Examples
    --------
    >>> from oil.motion.segmentation import UnitMotion
    >>> stand = UnitMotion("Standing,Straight,Flat", 0.0, 2.0, "Straight")
    >>> w = SimWalk([stand], np.array([0.0, 2.0]), np.zeros((2, 2)), np.zeros(2))
    >>> len(w.motions), w.vertical
    (1, False)
    """

    motions: list[UnitMotion]
    truth_t: np.ndarray
    truth_xy: np.ndarray
    truth_level: np.ndarray
    salient: dict[str, list[float]] = field(default_factory=dict)  # kind -> times
    start_floor: str = ""
    vertical: bool = False
    segments: list[tuple[str, float, dict[str, Any]]] = field(default_factory=list)  # true motions


class _Builder:
    """Accumulates ground-truth keyframes and observed motions along a walk."""

    def __init__(self, rng: np.random.Generator, cfg: SimConfig) -> None:
        self.rng, self.cfg = rng, cfg
        self.t = 0.0
        self.keys: list[tuple[float, float, float, float]] = []
        self.motions: list[tuple[str, float, float, float | None]] = []
        self.params: list[dict[str, Any]] = []
        self.sensed: dict[int, tuple[float, float]] = {}  # motion -> (heading_deg, steps)
        self.salient: dict[str, list[float]] = {"turn": [], "vertical": [], "door": []}

    def key(self, xy: Sequence[float] | np.ndarray, level: float) -> None:
        self.keys.append((self.t, float(xy[0]), float(xy[1]), float(level)))

    def motion(self, label: str, dur: float, yaw: float | None = None, **params: Any) -> None:
        self.motions.append((label, self.t, self.t + dur, yaw))
        if yaw is not None:
            params.setdefault("angle", abs(float(yaw)))
        self.params.append(params)
        self.t += dur


def _heading(a: np.ndarray, b: np.ndarray) -> float:
    d = np.asarray(b) - np.asarray(a)
    return float(np.arctan2(d[1], d[0]))


def _wrap(a: float) -> float:
    return float(np.angle(np.exp(1j * a)))


def _turn_label(delta: float) -> str:
    side = "Left" if delta > 0 else "Right"
    return (
        f"Walking,{side}UTurn,Flat" if abs(delta) > np.radians(135) else f"Walking,{side}Turn,Flat"
    )


def _graph(net: RouteNetwork, cfg: SimConfig, lift_m: float | None = None) -> csr_matrix:
    lift = cfg.lift_weight_m if lift_m is None else lift_m
    w = np.where(net.edge_kind == "elevator", lift, np.maximum(net.length, 1e-3))
    e = net.edges
    n = net.n_nodes
    return csr_matrix((np.r_[w, w], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), (n, n))


def _walk_path(
    net: RouteNetwork, rng: np.random.Generator, cfg: SimConfig, vertical: bool, dist_fn: DistFn
) -> list[int]:
    """Node path: a start node, then shortest paths to random destinations."""
    cand = np.flatnonzero((net.kind == "interior") & (net.category != "vertical"))
    cur = int(rng.choice(cand))
    path = [cur]
    length = 0.0
    need_vertical = vertical
    target_len = cfg.duration_s * 1.6  # metres, generous: stops and turns take time
    while length < target_len:
        here = net.level[cur]
        if need_vertical:
            pool = cand[net.level[cand] != here]
            need_vertical = False
            if not pool.size:  # a one-floor building: the walk stays flat
                pool = cand
        else:
            same_floor = not vertical or rng.random() < 0.8  # a flat walk stays on its floor
            pool = cand[net.level[cand] == here] if same_floor else cand
        dest = int(rng.choice(pool))
        dist, pred = dist_fn(cur)
        if not np.isfinite(dist[dest]) or dest == cur:
            continue
        seg = [dest]
        while seg[-1] != cur:
            seg.append(int(pred[seg[-1]]))
        seg = seg[::-1]
        path += seg[1:]
        length += float(dist[dest])
        cur = dest
    return path


def _edge_index(net: RouteNetwork) -> dict[tuple[int, int], int]:
    out = {}
    for j, (a, b) in enumerate(net.edges.tolist()):
        out[(a, b)] = out[(b, a)] = j
    return out


def _vertical(b: _Builder, net: RouteNetwork, j: int, u: int, v: int) -> None:
    rng = b.rng
    floors = abs(int(net.level[v]) - int(net.level[u]))
    up = net.level[v] > net.level[u]
    b.salient["vertical"].append(b.t)
    if net.edge_kind[j] == "elevator":
        b.motion("Standing,Straight,Flat", float(rng.uniform(3, 10)))
        b.key(net.xy[u], net.level[u])
        d = floors * FLOOR_H / float(rng.uniform(1.0, 1.6)) + 2.0
        b.motion(f"Standing,Straight,{'ElevatorUp' if up else 'ElevatorDown'}", d, floors=floors)
        b.key(net.xy[v], net.level[v])
        b.motion("Standing,Straight,Flat", float(rng.uniform(1.5, 3)))
        b.key(net.xy[v], net.level[v])
    else:
        lab = f"Walking,Straight,{'StairUp' if up else 'StairDown'}"
        half = floors * float(rng.uniform(4.5, 6.5))
        b.motion(lab, half, floors=0.5 * floors)
        side = "Left" if rng.random() < 0.5 else "Right"
        b.motion(f"Walking,{side}Turn,{'StairUp' if up else 'StairDown'}", 1.5, 180.0)
        b.motion(lab, half, floors=0.5 * floors)
        b.key(net.xy[v], net.level[v])


def _turn(
    b: _Builder, delta: float, xy: np.ndarray, level: float, walk_end: Callable[[], None]
) -> None:
    """A heading change of ``delta`` at a node: a turn motion unless walked through."""
    cfg, rng = b.cfg, b.rng
    weak = abs(delta) < np.radians(60) and rng.random() < cfg.weak_turn_miss
    if abs(delta) > np.radians(cfg.turn_threshold_deg) and not weak:
        walk_end()
        b.key(xy, level)
        b.salient["turn"].append(b.t)
        yaw = np.degrees(delta) + cfg.turn_noise_deg * float(rng.standard_normal())
        b.motion(_turn_label(delta), float(rng.uniform(1.0, 2.0)), float(yaw))


def _node_events(b: _Builder, net: RouteNetwork, v: int, walk_end: Callable[[], None]) -> bool:
    """Door openings and stops at node v; True if the walk run must end here."""
    cfg, rng = b.cfg, b.rng
    stop = False
    if net.door[v] and rng.random() < cfg.door_detect:
        walk_end()
        b.salient["door"].append(b.t)
        b.motion("DoorOpen", float(rng.uniform(1.2, 2.2)))
        stop = True
    elif not net.door[v] and rng.random() < cfg.false_door:
        walk_end()
        b.motion("DoorOpen", float(rng.uniform(1.2, 2.2)))
        stop = True
    if rng.random() < cfg.stop_prob:
        walk_end()
        b.motion("Standing,Straight,Flat", float(rng.uniform(2, 8)))
        stop = True
    return stop


class _Sensors:
    """Heading and step counts of the walk segments, from their own random stream."""

    def __init__(
        self, rng: np.random.Generator, cfg: SimConfig, speed: float, offset_deg: float
    ) -> None:
        self.rng, self.cfg = rng, cfg
        self.stride = speed / float(rng.uniform(*cfg.cadence_range))
        self.offset = offset_deg + cfg.heading_device_sd_deg * float(rng.standard_normal())

    def walk(
        self, start: np.ndarray, end: np.ndarray, dist: float, z: float
    ) -> tuple[float, float]:
        """(heading_deg, steps) of a walk from ``start`` to ``end`` of length ``dist`` whose
        speed deviates by ``z`` standard deviations (faster walking: longer strides)."""
        c, rng = self.cfg, self.rng
        stride = self.stride * (
            1 + 0.5 * c.speed_jitter * z + c.stride_jitter * rng.standard_normal()
        )
        steps = max(dist / max(stride, 0.2) + c.step_count_sd * rng.standard_normal(), 0.0)
        head = np.degrees(_heading(start, end)) + self.offset
        head += c.heading_noise_deg * float(rng.standard_normal())
        if rng.random() < c.heading_disturbed:
            head += c.heading_disturbed_deg * float(rng.standard_normal())
        return float((head + 180) % 360 - 180), float(steps)


def simulate_walk(
    net: RouteNetwork,
    rng: np.random.Generator,
    *,
    vertical: bool,
    cfg: SimConfig | None = None,
    dist_fn: DistFn | None = None,
    sensor_rng: np.random.Generator | None = None,
    heading_offset_deg: float = 0.0,
) -> SimWalk:
    """One simulated walk (see the module docstring): a node path, then the motions a
    phone would report along it and the true trajectory at 3 Hz.

    Parameters
    ----------
    net : RouteNetwork
        The building's route network.
    rng : numpy.random.Generator
        The walk's random stream (path, speeds, turns, doors, stops, boundary jitter).
    vertical : bool
        Whether the walk first goes to another floor (stairs or lift).
    cfg : SimConfig or None, default=None
        The user and labeller errors (None: the defaults).
    dist_fn : callable or None, default=None
        Shortest paths from a node, as scipy's ``dijkstra`` (None: on the network with
        ``cfg.lift_weight_m`` per lift ride).
    sensor_rng : numpy.random.Generator or None, default=None
        Draws the heading and step counts (:class:`SimMotion`) apart from ``rng``, so
        that they leave the walk and its motions unchanged (None: a fixed stream).
    heading_offset_deg : float, default=0.0
        The building's offset of the heading sensor's frame.

    Returns
    -------
    SimWalk
        The observed motions and the ground truth.

    Examples
    --------
    >>> from oil.routes.build import build_route_network
    >>> from oil.sim.building import generate_office_building
    >>> b = generate_office_building(seed=1, floors=2, rooms_per_side=1, stairwells=1)
    >>> net = build_route_network(b)
    >>> cfg = SimConfig(duration_s=30.0)
    >>> w = simulate_walk(net, np.random.default_rng(0), vertical=True, cfg=cfg)
    >>> w.vertical, w.motions[0].label, bool(np.all(np.diff(w.truth_t) > 0))
    (True, 'Standing,Straight,Flat', True)
    """
    cfg = cfg or SimConfig()
    path = _walk_path(net, rng, cfg, vertical, dist_fn or _dijkstra_fn(net, cfg))
    b = _Builder(rng, cfg)
    speed = float(rng.uniform(*cfg.speed_range))
    sensors = _Sensors(
        sensor_rng if sensor_rng is not None else np.random.default_rng(0),
        cfg,
        speed,
        heading_offset_deg,
    )
    walker = _Walker(b, net, speed, sensors, path[0])
    walker.stand(net.xy[path[0]], net.level[path[0]], (2, 5))
    eidx = _edge_index(net)
    for u, v in zip(path[:-1], path[1:], strict=True):
        if b.t + walker.run / speed > cfg.duration_s:
            break
        walker.edge(eidx[(u, v)], u, v)
    walker.walk_end()
    walker.stand(b.keys[-1][1:3], b.keys[-1][3], (2, 4))
    return _finish(b, net, path, cfg)


def _dijkstra_fn(net: RouteNetwork, cfg: SimConfig) -> DistFn:
    """Shortest paths from a node on the network with ``cfg``'s lift cost."""
    g = _graph(net, cfg)

    def dist_fn(src: int) -> tuple[np.ndarray, np.ndarray]:
        # scipy-stubs lacks the scalar-``indices`` overload (1-D results)
        return dijkstra(g, indices=src, return_predecessors=True)  # type: ignore[call-overload]

    return dist_fn


class _Walker:
    """The walk along a node path, edge by edge: the pending straight walk is emitted as
    one motion when a turn, door, stop or vertical transition interrupts it."""

    def __init__(
        self, b: _Builder, net: RouteNetwork, speed: float, sensors: _Sensors, start: int
    ) -> None:
        self.b, self.net, self.speed, self.sensors = b, net, speed, sensors
        self.run = 0.0  # walk length pending
        self.ends = [net.xy[start], net.xy[start]]  # the pending walk's start and end points
        self.heading: float | None = None

    def stand(self, xy: Sequence[float] | np.ndarray, level: float, secs: tuple[int, int]) -> None:
        """A stop of ``secs`` (uniform range, s) at ``xy``, keyframed on both sides."""
        b = self.b
        b.key(xy, level)
        b.motion("Standing,Straight,Flat", float(b.rng.uniform(*secs)))
        b.key(xy, level)

    def walk_end(self) -> None:
        """Emit the pending walk, if any, at this walk segment's speed."""
        if self.run > 0.05:
            b = self.b
            z = float(b.rng.standard_normal())
            v = self.speed * (1 + b.cfg.speed_jitter * z)
            b.sensed[len(b.motions)] = self.sensors.walk(self.ends[0], self.ends[1], self.run, z)
            b.motion("Walking,Straight,Flat", self.run / max(v, 0.3))
            self.run = 0.0

    def _end_at(self, v: int) -> None:
        """Emit the pending walk with a keyframe at node v, which it reaches."""
        self.walk_end()
        self.b.key(self.net.xy[v], self.net.level[v])

    def edge(self, j: int, u: int, v: int) -> None:
        """Edge ``j`` from node u to v: a vertical transition, or walking with a turn at u
        and the events at v."""
        b, net = self.b, self.net
        if net.edge_kind[j] in ("stair", "elevator"):
            self.walk_end()
            b.key(net.xy[u], net.level[u])
            _vertical(b, net, j, u, v)
            self.heading = None
            return
        h = _heading(net.xy[u], net.xy[v])
        if self.heading is not None:
            _turn(b, _wrap(h - self.heading), net.xy[u], net.level[u], self.walk_end)
        self.heading = h
        self.ends[:] = [net.xy[u] if self.run == 0.0 else self.ends[0], net.xy[v]]
        self.run += float(net.length[j])
        if _node_events(b, net, v, lambda: self._end_at(v)):
            b.key(net.xy[v], net.level[v])
            return
        # no event: keyframe at v when the walk ends later; track position by length
        b.keys.append((np.nan, float(net.xy[v][0]), float(net.xy[v][1]), float(net.level[v])))


def _finish(b: _Builder, net: RouteNetwork, path: list[int], cfg: SimConfig) -> SimWalk:
    """Resolve keyframe times (nodes passed mid-walk: by distance) and jitter motions."""
    keys = np.array(b.keys, float)
    t = keys[:, 0].copy()
    # nodes passed inside a walk run get times by linear distance between timed keys
    known = np.flatnonzero(np.isfinite(t))
    cum = np.r_[0.0, np.cumsum(np.hypot(*np.diff(keys[:, 1:3], axis=0).T))]
    for a, c in zip(known[:-1], known[1:], strict=True):
        if c - a > 1:
            span = cum[c] - cum[a]
            frac = (
                (cum[a + 1 : c] - cum[a]) / span if span > 0 else np.linspace(0, 1, c - a + 1)[1:-1]
            )
            t[a + 1 : c] = t[a] + frac * (t[c] - t[a])
    keys[:, 0] = t
    keys = keys[np.isfinite(t)]
    end = b.t
    ft = np.arange(0.0, end, 1 / 3)
    order = np.argsort(keys[:, 0], kind="stable")
    keys = keys[order]
    x = np.interp(ft, keys[:, 0], keys[:, 1])
    y = np.interp(ft, keys[:, 0], keys[:, 2])
    lev = np.interp(ft, keys[:, 0], keys[:, 3])
    rng = b.rng
    motions: list[UnitMotion] = []
    bounds = np.array([m[1] for m in b.motions] + [b.motions[-1][2]])
    jit = bounds + cfg.boundary_jitter_s * rng.standard_normal(len(bounds))
    jit[0], jit[-1] = bounds[0], bounds[-1]
    jit = np.maximum.accumulate(jit)
    for k, ((lab, s0, e0, yaw), s, e) in enumerate(zip(b.motions, jit[:-1], jit[1:], strict=True)):
        if e - s > 0.2:
            head, steps = b.sensed.get(k, (None, None))
            if steps is not None:  # steps counted over the detected interval
                steps *= (e - s) / max(e0 - s0, 1e-9)
            motions.append(SimMotion(lab, float(s), float(e), "", yaw, head, steps))
    return SimWalk(
        motions=motions,
        truth_t=ft,
        truth_xy=np.column_stack([x, y]),
        truth_level=np.round(lev).astype(int),
        salient=b.salient,
        start_floor=str(net.floor[path[0]]),
        vertical=bool(len(b.salient["vertical"])),
        segments=[(m[0], m[2] - m[1], p) for m, p in zip(b.motions, b.params, strict=True)],
    )


def simulate_walks(
    net: RouteNetwork,
    n: int,
    seed: int = 0,
    cfg: SimConfig | None = None,
    heading_offset_deg: float | None = None,
) -> list[SimWalk]:
    """``n`` walks, the first ``vertical_share`` of them with a vertical transition; the
    heading sensor's offset is the building's (:func:`heading_offset` of ``seed``) unless
    given.

    Parameters
    ----------
    net : RouteNetwork
        The building's route network.
    n : int
        Walks simulated.
    seed : int, default=0
        Seed of the walks (one random stream, walk after walk; the sensor channels have
        their own per walk, so they leave the walks unchanged).
    cfg : SimConfig or None, default=None
        The user and sensor errors (None: the defaults).
    heading_offset_deg : float or None, default=None
        The heading sensor's offset (None: :func:`heading_offset` of ``seed``).

    Returns
    -------
    list of SimWalk
        The walks, with their observed motions and ground truth.

    Examples
    --------
    >>> from oil.routes.build import build_route_network
    >>> from oil.sim.building import generate_office_building
    >>> b = generate_office_building(seed=1, floors=2, rooms_per_side=1, stairwells=1)
    >>> net = build_route_network(b)
    >>> walks = simulate_walks(net, 4, seed=0, cfg=SimConfig(duration_s=30.0))
    >>> [w.vertical for w in walks]  # ceil(0.75 * 4) vertical
    [True, True, True, False]
    """
    cfg = cfg or SimConfig()
    rng = np.random.default_rng(seed)
    graphs = {False: _graph(net, cfg), True: _graph(net, cfg, lift_m=2.0)}
    caches: dict[bool, dict[int, tuple[np.ndarray, np.ndarray]]] = {False: {}, True: {}}

    def dist_for(lift_user: bool) -> DistFn:
        def dist_fn(src: int) -> tuple[np.ndarray, np.ndarray]:
            cache = caches[lift_user]
            if src not in cache:
                # scipy-stubs lacks the scalar-``indices`` overload (1-D results)
                cache[src] = dijkstra(  # type: ignore[call-overload]
                    graphs[lift_user], indices=src, return_predecessors=True
                )
            return cache[src]

        return dist_fn

    n_vert = int(np.ceil(cfg.vertical_share * n))
    offset = heading_offset(seed) if heading_offset_deg is None else heading_offset_deg
    out = []
    for i in range(n):
        lift_user = bool(rng.random() < cfg.lift_user_share)
        out.append(
            simulate_walk(
                net,
                rng,
                vertical=i < n_vert,
                cfg=cfg,
                dist_fn=dist_for(lift_user),
                sensor_rng=np.random.default_rng([seed, 7, i]),
                heading_offset_deg=offset,
            )
        )
    return out


def heading_offset(seed: int) -> float:
    """The building's heading-sensor offset (degrees): magnetic north against the floor
    plan's frame, drawn uniformly per building seed.

    Parameters
    ----------
    seed : int
        The building's seed (the same offset for every walk in it).

    Returns
    -------
    float
        Degrees in [-180, 180).

    Examples
    --------
    >>> -180 <= heading_offset(0) < 180
    True
    """
    return float(np.random.default_rng([seed, 7]).uniform(-180, 180))


# ---- end to end: IMU simulator -> CRF labeller -> segmentation ---------------------------


def train_labeller(
    n: int = 8, seed: int = 100, duration_s: float = 180.0, max_iterations: int = 80
) -> MotionLabeller:
    """A CRF motion labeller trained on the IMU simulator's own random scenarios.

    Parameters
    ----------
    n : int
        Simulated recordings to train on.
    seed : int
        Seed of the scenarios.
    duration_s : float
        Length of each recording (s).
    max_iterations : int
        The CRF optimiser's iterations at most.

    Returns
    -------
    MotionLabeller
        The fitted labeller.

    Examples
    --------
    >>> lab = train_labeller(n=1, duration_s=20.0, max_iterations=3)  # a tiny, quick fit
    >>> type(lab).__name__
    'MotionLabeller'
    """
    from oil.motion.features import FeatureConfig, extract, labels_at
    from oil.motion.labeller import MotionLabeller
    from oil.sim.imu import simulate_many

    recs = simulate_many(n, seed=seed, duration_s=duration_s)
    cfg = FeatureConfig()
    tables = [extract(r.log, cfg) for r in recs]
    labels = [
        labels_at(r.sample_t, r.sample_labels, t.frame_t) for r, t in zip(recs, tables, strict=True)
    ]
    return MotionLabeller(max_iterations=max_iterations).fit([r.log for r in recs], labels, tables)


def end_to_end_motions(
    walk: SimWalk,
    labeller: MotionLabeller,
    seed: int = 0,
    *,
    gyro_yaw: bool = False,
    steps: bool = False,
    heading_offset_deg: float | None = None,
    sim: SimConfig | None = None,
) -> list[UnitMotion]:
    """The walk's true motions through the IMU simulator, the labeller and segmentation.

    ``gyro_yaw``: each motion's heading change from the gyroscope's yaw rate about 'up'
    (``oil.motion.preprocess``), so that turns are measured rather than ±90°/180° by label;
    ``steps``: each motion's step count from the accelerometer (``oil.motion.pdr``);
    ``heading_offset_deg``: each walk's absolute heading, from the true trajectory over the
    walk as segmented (the IMU simulator's heading is not tied to the floor plan) with the
    heading errors of ``sim`` (:class:`SimConfig`) and this building offset.

    Parameters
    ----------
    walk : SimWalk
        The walk (its true motions, ``segments``, drive the IMU simulator).
    labeller : MotionLabeller
        The fitted labeller (:func:`train_labeller`).
    seed : int
        Seed of the IMU simulation.
    gyro_yaw, steps : bool
        Measure turns from the gyroscope and count steps (see above).
    heading_offset_deg : float, optional
        The building's heading offset (None: no absolute heading).
    sim : SimConfig, optional
        The heading errors (default ``SimConfig()``).

    Returns
    -------
    list of UnitMotion
        The segmented motions, in time order.

    Examples
    --------
    >>> from oil.routes.build import build_route_network
    >>> from oil.sim.building import generate_office_building
    >>> b = generate_office_building(seed=1, floors=2, rooms_per_side=1, stairwells=1)
    >>> net = build_route_network(b)
    >>> walk = simulate_walk(net, np.random.default_rng(0), vertical=False,
    ...                      cfg=SimConfig(duration_s=30.0))
    >>> motions = end_to_end_motions(walk, train_labeller(n=1, duration_s=20.0, max_iterations=3))
    >>> all(isinstance(m, UnitMotion) for m in motions), motions[0].start_s
    (True, 0.0)
    """
    from oil.motion.segmentation import segment
    from oil.sim.imu import Segment, simulate

    rec = simulate([Segment(lab, dur, dict(p)) for lab, dur, p in walk.segments], seed=seed)
    table = labeller.features(rec.log)
    labels = labeller.predict_table(table)
    frame_t = table.frame_t - rec.log.t0
    yaw = _frame_yaw(rec.log, table.frame_t) if gyro_yaw else None
    motions = segment(labels, frame_t, yaw_rate=yaw)
    if yaw is not None:
        motions = split_turns(motions, frame_t, yaw)
    if not steps and heading_offset_deg is None:
        return motions
    from oil.motion.pdr import detect_steps

    st = detect_steps(rec.log.acc.t, rec.log.acc.values) - rec.log.t0
    sensors = _Sensors(np.random.default_rng([seed, 17]), sim or SimConfig(), 1.3, 0.0)
    if heading_offset_deg is not None:
        sensors.offset += heading_offset_deg
    out: list[UnitMotion] = []
    for m in motions:
        n = float(np.count_nonzero((st >= m.start_s) & (st < m.end_s))) if steps else None
        head = None
        if heading_offset_deg is not None and m.label == "Walking,Straight,Flat":
            ends = [np.array([np.interp(t, walk.truth_t, walk.truth_xy[:, k]) for k in (0, 1)])
                    for t in (m.start_s, m.end_s)]  # fmt: skip
            head = sensors.walk(ends[0], ends[1], 1.0, 0.0)[0]
        out.append(SimMotion(m.label, m.start_s, m.end_s, m.direction, m.yaw_change_deg, head, n))
    return out


def split_turns(
    motions: Sequence[UnitMotion],
    frame_t: np.ndarray,
    yaw_rate: np.ndarray,
    min_deg: float = 45.0,
    frame_s: float = 1 / 3,
) -> list[UnitMotion]:
    """Walks whose gyroscope heading change is at least ``min_deg`` hold a turn the
    labeller missed: each becomes walk, turn (where the heading changed, between 10 % and
    90 % of the change, at least 1 s) and walk.

    Parameters
    ----------
    motions : sequence of UnitMotion
        Segmented motions with their gyroscope heading change (``yaw_change_deg``).
    frame_t : ndarray, shape (n,)
        Labeller frame centres (s).
    yaw_rate : ndarray, shape (n,)
        Mean yaw rate per frame (rad/s, counter-clockwise).
    min_deg : float, default=45.0
        Smallest heading change of a walk that is split.
    frame_s : float, default=1/3
        Frame length (s).

    Returns
    -------
    list of UnitMotion
        The motions, each such walk replaced by walk, turn, walk (a walk part shorter than
        0.3 s is left out); the heading change is shared out among the parts.

    Examples
    --------
    >>> t = np.arange(0.0, 10.0, 1 / 3) + 1 / 6
    >>> rate = np.where((t > 4) & (t < 6), np.radians(45.0), 0.0)  # 90 degrees left
    >>> walk = UnitMotion("Walking,Straight,Flat", 0.0, 10.0, "", 90.0)
    >>> [(m.label[8:], round(m.start_s), round(m.end_s)) for m in split_turns([walk], t, rate)]
    [('Straight,Flat', 0, 4), ('LeftTurn,Flat', 4, 6), ('Straight,Flat', 6, 10)]
    """
    cum = np.r_[0.0, np.cumsum(np.degrees(yaw_rate) * frame_s)]
    edges = np.r_[frame_t - frame_s / 2, frame_t[-1] + frame_s / 2] if len(frame_t) else cum
    out: list[UnitMotion] = []
    for m in motions:
        yaw = m.yaw_change_deg
        if m.label != "Walking,Straight,Flat" or yaw is None or abs(yaw) < min_deg:
            out.append(m)
            continue
        c = np.interp(np.linspace(m.start_s, m.end_s, 64), edges, cum)
        frac = (c - c[0]) / yaw
        grid = np.linspace(m.start_s, m.end_s, 64)
        a = float(grid[np.argmax(frac >= 0.1)])
        b = float(grid[np.argmax(frac >= 0.9)])
        mid, half = (a + b) / 2, max(b - a, 1.0) / 2
        a, b = max(m.start_s, mid - half), min(m.end_s, mid + half)
        ya = float(np.interp(a, edges, cum) - np.interp(m.start_s, edges, cum))
        yb = float(np.interp(m.end_s, edges, cum) - np.interp(b, edges, cum))
        if a - m.start_s > 0.3:
            out.append(UnitMotion(m.label, m.start_s, a, m.direction, ya))
        out.append(UnitMotion(_turn_label(np.radians(yaw)), a, b, "", yaw - ya - yb))
        if m.end_s - b > 0.3:
            out.append(UnitMotion(m.label, b, m.end_s, m.direction, yb))
    return out


def _frame_yaw(log: Any, frame_t: np.ndarray, frame_s: float = 1 / 3) -> np.ndarray:
    """Mean yaw rate (rad/s, about 'up') over each labeller frame centred at ``frame_t``."""
    from oil.motion.preprocess import preprocess

    pre = preprocess(log)
    if pre.yaw is None:
        return np.zeros(len(frame_t))
    dt = np.diff(pre.t, prepend=pre.t[0])
    cum = np.cumsum(pre.yaw * dt)
    lo = np.interp(frame_t - frame_s / 2, pre.t, cum)
    hi = np.interp(frame_t + frame_s / 2, pre.t, cum)
    return (hi - lo) / frame_s


# ---- WiFi fusion ------------------------------------------------------------------------


@dataclass(frozen=True)
class WiFiSimConfig:
    """WiFi along the walks and the organic room binds behind the fingerprints.

    Parameters
    ----------
    aps_per_floor : int, default=6
        Access points placed per floor.
    binds_per_space : float, default=3.0
        Organic binds per room, on average (rooms drawn uniformly).
    scans_per_bind : int, default=10
        Scans in each bind.
    bind_error : float, default=0.1
        Share of binds claimed for a wrong room (no bind filter is applied).
    interval_s : tuple of float, default=(2.0, 4.0)
        Range of the time between scans along a walk (s).
    latency_s : tuple of float, default=(0.2, 1.2)
        Range of the time a scan is measured before it is reported (s).
    features : str, default="strength"
        The naive-Bayes localizer's features (Eq. 2.4 / 4.2 / 4.3).
    temperature_scale : float, default=1.0
        Times the emission temperature fitted on single held-out scans.

    Examples
    --------
    >>> WiFiSimConfig().binds_per_space
    3.0
    """

    aps_per_floor: int = 6
    binds_per_space: float = 3.0  # organic binds per room, on average (rooms drawn uniformly)
    scans_per_bind: int = 10
    bind_error: float = 0.1  # binds claimed for a wrong room (no bind filter applied)
    interval_s: tuple[float, float] = (2.0, 4.0)  # between scans along a walk
    latency_s: tuple[float, float] = (0.2, 1.2)  # scan measured this long before reported
    features: str = "strength"  # the naive-Bayes localizer's rule (Eq. 2.4 / 4.2 / 4.3)
    temperature_scale: float = 1.0  # times the temperature fitted on single held-out scans


def wifi_fusion(
    building: Building,
    graph: StateGraph,
    model: MatchModel,
    walks: Sequence[SimWalk],
    grid: np.ndarray,
    seed: int,
    cfg: WiFiSimConfig,
    progress: Callable[[str], object] | None = None,
) -> dict[str, Any]:
    """The walks again with WiFi: simulated scans along each walk (a random device model
    per walk), per-room fingerprints from simulated organic binds, each scan an extra
    emission factor (:class:`~oil.matching.room_wifi.RoomWiFi`); unknown start.

    Parameters
    ----------
    building : Building
        The building whose rooms are fingerprinted and whose walls the RF model sees.
    graph : StateGraph
        The matcher's states on the building's route network.
    model : MatchModel
        The motion model (precomputed), as for the motion-only runs.
    walks : sequence of SimWalk
        The walks (:func:`simulate_walks`).
    grid : ndarray
        Times (s) at which the error curves are read.
    seed : int
        Seed of the access points, the binds and each walk's scans and device.
    cfg : WiFiSimConfig
        The WiFi and bind settings.
    progress : callable or None, default=None
        Called with a line after every walk.

    Returns
    -------
    dict
        ``wifi_error_median_by_time`` (``_q1_``, ``_q3_``), ``wifi_time_to_5m_s``, ``..._at_120s``
        and ``wifi_setup`` (configuration, APs, binds, rooms, temperature, scans per walk).

    Examples
    --------
    >>> from oil.routes.build import build_route_network
    >>> from oil.sim.building import generate_office_building
    >>> b = generate_office_building(seed=1, floors=2, rooms_per_side=3, stairwells=2)
    >>> net = build_route_network(b)
    >>> graph = build_state_graph(net)
    >>> model = MatchModel(graph, MatchConfig()).precompute()
    >>> walks = simulate_walks(net, 1, seed=0, cfg=SimConfig(duration_s=30.0))
    >>> out = wifi_fusion(b, graph, model, walks, np.arange(0.0, 31.0), 0, WiFiSimConfig())
    >>> len(out["wifi_error_median_by_time"]), out["wifi_setup"]["rooms"]
    (31, 36)
    """
    from oil.sim.devices import THESIS_DEVICES
    from oil.sim.walk_wifi import scans_along

    rf, rb, room, temp = _wifi_setup(building, graph, seed, cfg)
    names = sorted(THESIS_DEVICES)
    res, n_scans = [], []
    for i, w in enumerate(walks):
        rng = np.random.default_rng([seed, 13, i])
        dev = THESIS_DEVICES[names[int(rng.integers(len(names)))]]
        scans = scans_along(
            w.truth_t,
            w.truth_xy,
            w.truth_level,
            rf,
            dev,
            rng,
            interval_s=cfg.interval_s,
            latency_s=cfg.latency_s,
        )
        n_scans.append(len(scans))
        timed = [(t, room.timed(sc, t)) for t, sc in scans if sc]
        res.append(run_walk(graph, model, w, timed=timed))
        if progress:
            progress(f"wifi {i + 1}/{len(walks)}: error at end {res[-1]['errors'][-1]:.1f} m")
    sw = summarise(walks, res, grid)
    setup = {"aps": len(rf.aps), "binds": rb.n_binds, "erroneous_binds": rb.n_erroneous}
    setup.update(rooms_bound=rb.rooms_bound, rooms=rb.rooms)
    return _wifi_result(sw, cfg, setup, temp, n_scans)


def _wifi_setup(
    building: Building, graph: StateGraph, seed: int, cfg: WiFiSimConfig
) -> tuple[RFModel, RoomBinds, RoomWiFi, float]:
    """:func:`wifi_fusion`'s RF model, room binds and WiFi emission (temperature fitted)."""
    from oil.localize.naive_bayes import NaiveBayesLocalizer
    from oil.matching.room_wifi import RoomWiFi
    from oil.sim.devices import THESIS_DEVICES
    from oil.sim.rf import RFModel, place_access_points
    from oil.sim.walk_wifi import room_fingerprints

    rf = RFModel(building, place_access_points(building, cfg.aps_per_floor, seed=seed), seed=seed)
    rb = room_fingerprints(
        building,
        rf,
        THESIS_DEVICES,
        binds_per_space=cfg.binds_per_space,
        scans_per_bind=cfg.scans_per_bind,
        p_error=cfg.bind_error,
        seed=seed,
    )
    loc = NaiveBayesLocalizer(cfg.features).fit(rb.db)  # type: ignore[arg-type]
    room = RoomWiFi(graph, loc)
    temp = room.fit_temperature(rb.held_out_scans, rb.held_out_rooms)
    room.temperature = temp * cfg.temperature_scale
    return rf, rb, room, temp


def _wifi_result(
    sw: dict[str, Any],
    cfg: WiFiSimConfig,
    setup: dict[str, Any],
    temp: float,
    n_scans: list[int],
) -> dict[str, Any]:
    """:func:`wifi_fusion`'s figures from the summary ``sw`` of its runs."""
    return {
        "wifi_error_median_by_time": _finite(sw["median"]),
        "wifi_error_q1_by_time": _finite(sw["q1"]),
        "wifi_error_q3_by_time": _finite(sw["q3"]),
        "wifi_time_to_5m_s": sw["time_to_5m_s"],
        "wifi_share_below_5m_at_120s": sw["share_below_5m_at_120s"],
        "wifi_setup": {
            **asdict(cfg),
            **setup,
            "temperature": temp,
            "scans_per_walk": float(np.mean(n_scans)),
        },
    }


# ---- running and scoring -----------------------------------------------------------------


def _error_curve(
    tracker_states: np.ndarray,
    graph: StateGraph,
    walk: SimWalk,
    obs: Sequence[Observation],
    upto: float,
) -> tuple[float, float]:
    """(3-D, horizontal) trajectory error up to ``upto``: the median pointwise error with
    a wrong floor costing ``FLOOR_H`` a floor (§8.4.2's metric, the targets'), and the same
    with the floor ignored (the floor-equivalent error: the floors of a generated building
    share one footprint, so a flat walk's floor is ambiguous from motion alone)."""
    from oil.matching.tracker import _positions

    sel = walk.truth_t <= upto
    if not sel.any():
        return float("nan"), float("nan")
    t = walk.truth_t[sel]
    x, y, level, _, _, _ = _positions(graph, tracker_states, obs, t)
    h2 = (x - walk.truth_xy[sel, 0]) ** 2 + (y - walk.truth_xy[sel, 1]) ** 2
    d = np.sqrt(h2 + (FLOOR_H * (level - walk.truth_level[sel])) ** 2)
    return float(np.median(d)), float(np.median(np.sqrt(h2)))


def run_walk(
    graph: StateGraph,
    model: MatchModel,
    walk: SimWalk,
    *,
    known_floor: bool = False,
    extra: list[np.ndarray] | None = None,
    timed: Sequence[tuple[float, Callable[[Observation], np.ndarray]]] | None = None,
    provisional: bool = True,
) -> dict[str, Any]:
    """Feed one walk motion by motion; the trajectory error after each update. ``timed``:
    independent observations (time, factor) such as WiFi scans
    (:meth:`OnlineTracker.add_timed_emission`). The error is that of the Viterbi path over
    every motion completed so far, those held for merging included (:meth:`OnlineTracker.peek`).

    Parameters
    ----------
    graph : StateGraph
        The network's state graph.
    model : MatchModel
        The model over ``graph`` (shared between walks).
    walk : SimWalk
        The simulated walk.
    known_floor : bool
        Start with the prior on the walk's start floor (else anywhere).
    extra : list of array, optional
        An extra log-emission per motion.
    timed : sequence of (float, callable), optional
        The timed observations.
    provisional : bool, default=True
        False: the error over the committed motions only.

    Returns
    -------
    dict
        ``times`` (end of each update, s), ``errors`` (the trajectory error then, m),
        ``errors_horizontal`` (the same with the floor ignored, m), ``step_ms`` (time
        per matcher step) and ``final_ll`` (the log-likelihood).

    Examples
    --------
    >>> from oil.matching.model import MatchModel
    >>> from oil.routes.build import build_route_network
    >>> from oil.sim.building import generate_office_building
    >>> b = generate_office_building(seed=1, floors=2, rooms_per_side=1, stairwells=1)
    >>> net = build_route_network(b)
    >>> walk = simulate_walk(net, np.random.default_rng(0), vertical=False,
    ...                      cfg=SimConfig(duration_s=30.0))
    >>> graph = build_state_graph(net)
    >>> res = run_walk(graph, MatchModel(graph), walk)
    >>> len(res["times"]) == len(res["errors"]), res["errors"][-1] < res["errors"][0]
    (True, True)
    """
    tr = make_tracker(graph, model.config, model=model)
    tr.reset(model.prior(floor=walk.start_floor) if known_floor else None)
    for t, f in timed or ():
        tr.add_timed_emission(t, f)
    times: list[float] = []
    errors, errors_h, step_ms = [], [], []
    for i, m in enumerate(walk.motions):
        n0, t0 = tr.n_steps, time.perf_counter()
        tr.update(m, None if extra is None else extra[i])
        dt = time.perf_counter() - t0
        view = tr.peek() if provisional else tr
        if tr.n_steps > n0:
            step_ms.append(1e3 * dt / (tr.n_steps - n0))
        if view.n_steps and (not times or view.observations_[-1].end_s > times[-1]):
            upto = view.observations_[-1].end_s
            e3, eh = _error_curve(view.best_path(), graph, walk, view.observations_, upto)
            errors.append(e3)
            errors_h.append(eh)
            times.append(upto)
    tr.flush()
    return {
        "times": times,
        "errors": errors,
        "errors_horizontal": errors_h,
        "step_ms": step_ms,
        "final_ll": tr.log_likelihood,
    }


def error_at(result: dict[str, Any], grid: np.ndarray) -> np.ndarray:
    """The stair-step error curve on a time grid (inf before the first estimate).

    Parameters
    ----------
    result : dict
        :func:`run_walk`'s result: ``times`` (s, increasing) at which the estimate changed,
        and its ``errors`` (m) from then on.
    grid : ndarray
        Times (s) to read the curve at.

    Returns
    -------
    ndarray, shape grid.shape
        The error in force at each time (inf before the first estimate or where NaN).

    Examples
    --------
    >>> error_at({"times": [2.0, 5.0], "errors": [9.0, 3.0]}, np.array([0.0, 2.0, 6.0])).tolist()
    [inf, 9.0, 3.0]
    """
    t = np.asarray(result["times"])
    e = np.asarray(result["errors"])
    k = np.searchsorted(t, grid, side="right") - 1
    out = np.where(k >= 0, e[np.clip(k, 0, None)] if len(e) else np.inf, np.inf)
    return np.where(np.isnan(out), np.inf, out)


def _time_to(median: np.ndarray, grid: np.ndarray, thr: float = 5.0) -> float | None:
    """First time after which the median stays below ``thr`` (to the end of the grid)."""
    below = median < thr
    if not below[-1]:
        return None
    k = len(below) - 1
    while k > 0 and below[k - 1]:
        k -= 1
    return float(grid[k])


def _salient_effect(
    walks: Sequence[SimWalk], results: Sequence[dict[str, Any]], grid: np.ndarray
) -> dict[str, dict[str, float]]:
    """Median error against the number of salient motions experienced (Fig. 8-7)."""
    out: dict[str, dict[str, float]] = {}
    for kind in ("turn", "vertical", "door"):
        by: dict[int, list[float]] = {}
        for w, r in zip(walks, results, strict=True):
            e = error_at(r, grid)
            cnt = np.searchsorted(np.sort(w.salient[kind]), grid, side="right")
            for c, v in zip(cnt.tolist(), e.tolist(), strict=True):
                by.setdefault(min(c, 8), []).append(v)
        out[kind] = {str(c): float(np.median(v)) for c, v in sorted(by.items())}
    return out


def summarise(
    walks: Sequence[SimWalk], results: Sequence[dict[str, Any]], grid: np.ndarray
) -> dict[str, Any]:
    """The error curves of ``results`` (one per walk) on ``grid``: median, quartiles, the
    time after which the median stays under 5 m, and the share under 5 m at 120 s.

    Parameters
    ----------
    walks : sequence of SimWalk
        The walks the results belong to, one per result.
    results : sequence of dict
        :func:`run_walk`'s results (``times``, ``errors``).
    grid : ndarray
        Times (s) the curves are read at (:func:`error_at`).

    Returns
    -------
    dict
        ``grid_s``, ``median``, ``q1``, ``q3`` (arrays on the grid), ``time_to_5m_s``
        (None if the median never stays under 5 m by 120 s), ``share_below_5m_at_120s``
        and ``curves`` (one row per walk); if every result has ``errors_horizontal``,
        also ``time_to_5m_floor_equivalent_s`` and
        ``share_below_5m_at_120s_floor_equivalent`` (the floor ignored).

    Examples
    --------
    >>> w = SimWalk([], np.arange(3.0), np.zeros((3, 2)), np.zeros(3))
    >>> s = summarise([w], [{"times": [2.0, 5.0], "errors": [9.0, 3.0]}], np.arange(0.0, 10.0))
    >>> s["time_to_5m_s"], s["median"][:6].tolist()
    (5.0, [inf, inf, 9.0, 9.0, 9.0, 3.0])
    """
    curves = np.array([error_at(r, grid) for r in results])
    with np.errstate(invalid="ignore"):  # inf (no estimate yet) is a valid worst error
        med = np.median(curves, axis=0)
        q1, q3 = np.percentile(curves, [25, 75], axis=0, method="lower")
    i120 = int(np.searchsorted(grid, 120.0))
    upto = grid[: i120 + 1] if i120 < len(grid) else grid
    at = min(i120, len(grid) - 1)
    out = {
        "grid_s": grid.tolist(),
        "median": med,
        "q1": q1,
        "q3": q3,
        "time_to_5m_s": _time_to(med, upto),
        "share_below_5m_at_120s": float((curves[:, at] < 5.0).mean()),
        "curves": curves,
    }
    if results and all("errors_horizontal" in r for r in results):  # the floor ignored
        hor = [{"times": r["times"], "errors": r["errors_horizontal"]} for r in results]
        ch = np.array([error_at(r, grid) for r in hor])
        with np.errstate(invalid="ignore"):
            out["time_to_5m_floor_equivalent_s"] = _time_to(np.median(ch, axis=0), upto)
        out["share_below_5m_at_120s_floor_equivalent"] = float((ch[:, at] < 5.0).mean())
    return out


def _finite(a: npt.ArrayLike) -> list[float | None]:
    return [float(v) if np.isfinite(v) else None for v in np.asarray(a, float)]


def evaluate(
    net: RouteNetwork,
    *,
    n_walks: int = 30,
    seed: int = 0,
    config: MatchConfig | None = None,
    sim: SimConfig | None = None,
    graph: StateGraph | None = None,
    png_dir: str | Path | None = None,
    progress: Callable[[str], object] | None = None,
    labeller: MotionLabeller | None = None,
    heading_train: int = 10,
    building: Building | None = None,
    wifi: WiFiSimConfig | None = None,
    e2e_gyro_yaw: bool = False,
    e2e_steps: bool = False,
) -> dict[str, Any]:
    """The 5(a) protocol: unknown start and known floor; errors, salient effects, timing.

    Parameters
    ----------
    net : RouteNetwork
        The building's route network.
    n_walks, seed, heading_train : int
        Walks, their seed, and the walks that first learn the heading (``heading_sigma``).
    config, sim, wifi : MatchConfig, SimConfig, WiFiSimConfig, optional
        Matcher and walk simulator parameters; ``wifi``: also WiFi fusion (:func:`wifi_fusion`).
    graph, building, png_dir, progress : optional
        State graph (built when None); building (for ``wifi``); figures' folder; a callback.
    labeller, e2e_gyro_yaw, e2e_steps : MotionLabeller, bool, bool
        Also end to end through the IMU simulator (:func:`end_to_end_motions`).

    Returns
    -------
    dict
        Error quartiles by time, time to 5 m, salient effects, timing and the settings.

    Examples
    --------
    >>> from oil.routes.build import build_route_network as routes
    >>> from oil.sim.building import generate_office_building as office
    >>> net = routes(office(seed=1, floors=2, rooms_per_side=1, stairwells=1))
    >>> evaluate(net, n_walks=2, sim=SimConfig(duration_s=30.0))["n_walks"]
    2
    """
    sim = sim or SimConfig()
    graph = graph or build_state_graph(net)
    config, heading_fit = _learn_heading(
        net, graph, config or MatchConfig(), sim, seed, heading_train
    )
    model = MatchModel(graph, config).precompute()
    walks = simulate_walks(net, n_walks, seed=seed, cfg=sim)
    run_walk(graph, model, walks[0])  # warm-up (compiled kernels) before anything is timed
    grid = np.arange(0.0, 121.0, 1.0)
    res_u, res_f = [], []
    for i, w in enumerate(walks):
        res_u.append(run_walk(graph, model, w))
        res_f.append(run_walk(graph, model, w, known_floor=True))
        if progress:
            progress(f"walk {i + 1}/{len(walks)}: error at end {res_u[-1]['errors'][-1]:.1f} m")
    su, sf = summarise(walks, res_u, grid), summarise(walks, res_f, grid)
    out = _headline(walks, graph, grid, su, sf, res_u)
    out.update(config=asdict(model.config), sim=asdict(sim), heading_fit=heading_fit)
    if wifi is not None:
        if building is None:
            raise ValueError("evaluate: WiFi fusion needs the building")
        out.update(wifi_fusion(building, graph, model, walks, grid, seed, wifi, progress))
        t_m, t_w = out["time_to_5m_s"], out["wifi_time_to_5m_s"]
        out["wifi_gain_s"] = None if t_m is None or t_w is None else t_m - t_w
    if labeller is not None:
        e2e_opts: dict[str, Any] = {"gyro_yaw": e2e_gyro_yaw, "steps": e2e_steps}
        if config.heading_sigma is not None:
            e2e_opts["heading_offset_deg"] = heading_offset(seed)
        out["end_to_end"] = _end_to_end(
            graph, model, walks, grid, seed, labeller, e2e_opts, progress
        )
    if png_dir is not None:
        _figures(Path(png_dir), out, su, sf, res_u)
    return out


def _headline(
    walks: Sequence[SimWalk],
    graph: StateGraph,
    grid: np.ndarray,
    su: dict[str, Any],
    sf: dict[str, Any],
    res_u: Sequence[dict[str, Any]],
) -> dict[str, Any]:
    """The figures of the unknown-start (``su``) and known-floor (``sf``) runs."""
    step_ms = np.concatenate([r["step_ms"] for r in res_u])
    return {
        "n_walks": len(walks),
        "n_vertical": int(sum(w.vertical for w in walks)),
        "mean_duration_s": float(np.mean([w.truth_t[-1] for w in walks])),
        "n_states": graph.n_states,
        "n_moves": graph.n_moves,
        "grid_s": grid.tolist(),
        "error_median_by_time": _finite(su["median"]),
        "error_q1_by_time": _finite(su["q1"]),
        "error_q3_by_time": _finite(su["q3"]),
        "error_median_by_time_known_floor": _finite(sf["median"]),
        "time_to_5m_s": su["time_to_5m_s"],
        "time_to_5m_known_floor_s": sf["time_to_5m_s"],
        "share_below_5m_at_120s": su["share_below_5m_at_120s"],
        "share_below_5m_at_120s_known_floor": sf["share_below_5m_at_120s"],
        # the floor ignored (floors of one footprint: a flat walk's floor is ambiguous);
        # reported beside the targets' 3-D metric, not in place of it
        "time_to_5m_floor_equivalent_s": su.get("time_to_5m_floor_equivalent_s"),
        "share_below_5m_at_120s_floor_equivalent": su.get(
            "share_below_5m_at_120s_floor_equivalent"
        ),
        "share_below_5m_at_120s_known_floor_floor_equivalent": sf.get(
            "share_below_5m_at_120s_floor_equivalent"
        ),
        "salient": _salient_effect(walks, res_u, grid),
        "per_motion_ms": {
            "mean": float(step_ms.mean()),
            "median": float(np.median(step_ms)),
            "p95": float(np.percentile(step_ms, 95)),
        },
    }


def _learn_heading(
    net: RouteNetwork,
    graph: StateGraph,
    config: MatchConfig,
    sim: SimConfig,
    seed: int,
    n_train: int,
) -> tuple[MatchConfig, dict[str, Any] | None]:
    """The building's heading offset and spread learned on ``n_train`` other walks."""
    if config.heading_sigma is None or n_train <= 0:
        return config, None
    from oil.matching.tracker import TrajectoryMatcher

    train = simulate_walks(
        net, n_train, seed=seed + 1000, cfg=sim, heading_offset_deg=heading_offset(seed)
    )
    off, sd = TrajectoryMatcher(graph, config).fit_heading([w.motions for w in train])
    fit = {
        "offset_deg": float(np.degrees(off)),
        "true_offset_deg": heading_offset(seed),
        "sigma_deg": float(np.degrees(sd)),
        "walks": n_train,
    }
    return config.with_(heading_offset=off, heading_sigma=sd), fit


def _end_to_end(
    graph: StateGraph,
    model: MatchModel,
    walks: Sequence[SimWalk],
    grid: np.ndarray,
    seed: int,
    labeller: MotionLabeller,
    opts: dict[str, Any],
    progress: Callable[[str], object] | None,
) -> dict[str, Any]:
    """Each walk's true motions through the IMU simulator and the labeller into the
    matcher (unknown start)."""
    res = []
    for i, w in enumerate(walks):
        motions = end_to_end_motions(w, labeller, seed=seed + i, **opts)
        res.append(run_walk(graph, model, SimWalk(motions, w.truth_t, w.truth_xy, w.truth_level)))
        if progress:
            progress(f"end to end {i + 1}/{len(walks)}: {len(motions)} motions")
    se = summarise(walks, res, grid)
    return {
        "error_median_by_time": _finite(se["median"]),
        "time_to_5m_s": se["time_to_5m_s"],
        "share_below_5m_at_120s": se["share_below_5m_at_120s"],
        "gyro_yaw": opts["gyro_yaw"],
        "steps": opts["steps"],
        "heading": "heading_offset_deg" in opts,
    }


def thesis_summary(
    net: RouteNetwork, graph: StateGraph, *, n_walks: int = 30, seed: int = 0
) -> dict[str, Any]:
    """The headline figures of the thesis's model (no extras) on the same walks.

    The reference that every option beyond the thesis (absolute heading, bends, steps,
    WiFi) is compared with: :func:`evaluate` with ``MatchConfig.thesis()`` and the default
    :class:`SimConfig`, on ``graph`` (for the thesis's model, one built with
    ``StateParams.thesis()``).

    Parameters
    ----------
    net : RouteNetwork
        The building's route network.
    graph : StateGraph
        Its matcher states (:func:`~oil.matching.states.build_state_graph`).
    n_walks : int, default=30
        Walks simulated.
    seed : int, default=0
        Seed of the walks (the same seed gives the same walks as :func:`evaluate`).

    Returns
    -------
    dict
        ``time_to_5m_s``, ``time_to_5m_known_floor_s``, ``share_below_5m_at_120s``,
        ``share_below_5m_at_120s_known_floor`` and ``error_median_by_time`` (per second,
        0-120 s).

    Examples
    --------
    >>> from oil.routes.build import build_route_network
    >>> from oil.sim.building import generate_office_building
    >>> b = generate_office_building(seed=1, floors=2, rooms_per_side=3, stairwells=2)
    >>> net = build_route_network(b)
    >>> from oil.matching.states import StateParams
    >>> s = thesis_summary(net, build_state_graph(net, StateParams.thesis()), n_walks=1)
    >>> sorted(s)[:2], len(s["error_median_by_time"])
    (['error_median_by_time', 'share_below_5m_at_120s'], 121)
    """
    out = evaluate(net, n_walks=n_walks, seed=seed, graph=graph, config=MatchConfig.thesis())
    keys = (
        "time_to_5m_s",
        "time_to_5m_known_floor_s",
        "share_below_5m_at_120s",
        "share_below_5m_at_120s_known_floor",
        "error_median_by_time",
    )
    return {k: out[k] for k in keys}


def _figures(
    d: Path,
    out: dict[str, Any],
    su: dict[str, Any],
    sf: dict[str, Any],
    res_u: Sequence[dict[str, Any]],
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from oil.eval.figures import save_figure

    d.mkdir(parents=True, exist_ok=True)
    grid = np.asarray(out["grid_s"])
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    clip = 60.0
    ax[0].fill_between(grid, np.minimum(su["q1"], clip), np.minimum(su["q3"], clip), alpha=0.3)
    ax[0].plot(grid, np.minimum(su["median"], clip), label="median")
    ax[0].axhline(5, ls=":", c="k")
    ax[0].set(xlabel="time (s)", ylabel="trajectory error (m)", title="Fig. 8-6a analogue")
    bins = [0, 2, 5, 10, 20, np.inf]
    curves = su["curves"]
    shares = np.array(
        [((curves >= a) & (curves < b)).mean(0) for a, b in zip(bins[:-1], bins[1:], strict=True)]
    )
    ax[1].stackplot(grid, shares, labels=["<2 m", "2-5 m", "5-10 m", "10-20 m", ">20 m"])
    ax[1].set(xlabel="time (s)", ylabel="share of walks", title="Fig. 8-6b analogue")
    ax[1].legend(loc="upper right", fontsize=7)
    save_figure(fig, d / "fig8-6_error_over_time.png")

    fig, ax = plt.subplots(1, 3, figsize=(12, 3.5))
    for a, kind in zip(ax, ("turn", "vertical", "door"), strict=True):
        eff = out["salient"][kind]
        a.bar(list(eff), [min(v, clip) for v in eff.values()])
        a.set(xlabel=f"{kind} motions so far", ylabel="median error (m)", title=f"Fig. 8-7 {kind}")
    save_figure(fig, d / "fig8-7_salient.png")

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(grid, np.minimum(su["median"], clip), label="floor unknown")
    ax.plot(grid, np.minimum(sf["median"], clip), label="floor known")
    if "wifi_error_median_by_time" in out:
        wm = np.array([np.inf if v is None else v for v in out["wifi_error_median_by_time"]])
        ax.plot(grid, np.minimum(wm, clip), label="floor unknown, WiFi fusion")
    ax.axhline(5, ls=":", c="k")
    ax.set(xlabel="time (s)", ylabel="median trajectory error (m)", title="Fig. 8-8 analogue")
    ax.legend()
    save_figure(fig, d / "fig8-8_known_floor.png")

    fig, ax = plt.subplots(figsize=(6, 4))
    for r in res_u[:10]:
        ax.plot(np.arange(1, len(r["step_ms"]) + 1), np.cumsum(r["step_ms"]), lw=0.8)
    ax.set(xlabel="motions T", ylabel="cumulative update time (ms)", title="Fig. 8-9a analogue")
    save_figure(fig, d / "fig8-9a_time_vs_T.png")


def write_json(out: dict[str, Any], path: str | Path) -> None:
    """Write :func:`evaluate`'s result as indented JSON.

    Parameters
    ----------
    out : dict
        The result (JSON-able: lists, not arrays).
    path : str or Path
        The file written (replaced if it exists).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     write_json({"n_walks": 2}, pathlib.Path(tmp, "out.json"))
    ...     print(pathlib.Path(tmp, "out.json").read_text())
    {
     "n_walks": 2
    }
    """
    Path(path).write_text(json.dumps(out, indent=1))
