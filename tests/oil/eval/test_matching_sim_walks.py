"""The 5(a) walk simulator's output pinned: a seeded walk stays the same walk.

``simulate_walk`` draws from its random stream in one fixed order (path, speed, stops,
turns, doors, walk speeds, boundary jitter); reordering the draws changes every walk of
``oil match eval --data sim`` and every figure measured on them. These tests pin a small
seeded set of walks (values rounded to 1e-6 m / s / degree, so that last-bit floating-point
differences between platforms do not count) by a hash and by a few exact values.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from oil.eval.matching_sim import SimConfig, SimMotion, SimWalk, simulate_walk, simulate_walks
from oil.routes.build import build_route_network
from oil.sim.building import generate_office_building


def _r(x: object) -> object:
    """``x`` with every float rounded to 6 decimals (None, str, int kept)."""
    if isinstance(x, float | np.floating):
        return round(float(x), 6) + 0.0  # + 0.0: no -0.0
    if isinstance(x, dict):
        return {k: _r(v) for k, v in sorted(x.items())}
    if isinstance(x, list | tuple):
        return [_r(v) for v in x]
    return x


def _fingerprint(w: SimWalk) -> str:
    motions = [
        (m.label, m.start_s, m.end_s, m.direction, m.yaw_change_deg)
        + ((m.heading_deg, m.steps) if isinstance(m, SimMotion) else ())
        for m in w.motions
    ]
    parts = [
        motions,
        w.truth_t.tolist(),
        w.truth_xy.tolist(),
        w.truth_level.tolist(),
        w.salient,
        w.start_floor,
        w.vertical,
        [list(s) for s in w.segments],
    ]
    return repr(_r(parts))


def _digest(walks: list[SimWalk]) -> str:
    return hashlib.sha256("\n".join(map(_fingerprint, walks)).encode()).hexdigest()[:16]


@pytest.fixture(scope="module")
def net():
    b = generate_office_building(seed=1, floors=2, rooms_per_side=3, stairwells=2)
    return build_route_network(b)


def test_seeded_walks_are_pinned(net):
    walks = simulate_walks(net, 3, seed=5, cfg=SimConfig(duration_s=60.0))
    assert _digest(walks) == PINNED_WALKS


def test_seeded_walk_exact_values(net):
    w = simulate_walk(net, np.random.default_rng(3), vertical=True, cfg=SimConfig(duration_s=40.0))
    head = [(m.label, round(m.start_s, 6), round(m.end_s, 6)) for m in w.motions[:3]]
    assert head == PINNED_HEAD
    assert (len(w.motions), len(w.truth_t), w.start_floor) == PINNED_SHAPE
    assert round(float(w.truth_xy.sum()), 6) == PINNED_XY_SUM


#: Measured on the code before simulate_walk was split into steps (9054a2d) and after.
PINNED_WALKS = "27ed5c2e3bed80c4"
PINNED_HEAD = [
    ("Standing,Straight,Flat", 0.0, 3.357526),
    ("Walking,Straight,Flat", 3.357526, 5.852141),
    ("Walking,LeftTurn,Flat", 5.852141, 6.848222),
]
PINNED_SHAPE = (13, 127, "F1")
PINNED_XY_SUM = 1283.707361


def test_walks_on_a_one_floor_building_stay_on_it():
    # A walk meant to change floors drew its destination from the other floors' nodes:
    # with one floor that pool was empty ("a cannot be empty unless no samples are
    # taken"), so `oil match simulate` failed on any one-floor plan.
    net = build_route_network(generate_office_building(floors=1, rooms_per_side=2))
    walks = simulate_walks(net, 4, seed=0, cfg=SimConfig(duration_s=20))
    assert [w.vertical for w in walks] == [False] * 4
    assert all(set(w.truth_level.tolist()) == {0} and w.motions for w in walks)
