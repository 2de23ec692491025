"""On-device tracking (``OilDevice.track``): the route-network HMM from the cached network,
offline, with WiFi scans entering as an extra emission factor."""

from __future__ import annotations

import numpy as np
import pytest

from client import DeviceTracker, OilDevice
from oil.motion.segmentation import UnitMotion
from tests.client.conftest import offline_client
from tests.client.test_localize import SIG, imported, post_bind  # noqa: F401 - fixtures
from tests.client.test_prefetch import scan
from tests.server.services.test_organic import body

STAND = "Standing,Straight,Flat"


@pytest.fixture
def offline_device(imported, post_bind, oil_client, user_token, tmp_path) -> OilDevice:  # noqa: F811
    """A device that cached the tiny building's fingerprints and route network, then lost
    its network."""
    for sp, aps in SIG.items():
        post_bind(body(sp, aps))
    online = OilDevice(oil_client(user_token), cache=tmp_path)
    online.fingerprints("tiny")
    online.routes("tiny")
    online.close()
    return OilDevice(offline_client(user_token), cache=tmp_path)


def test_track_offline_fuses_wifi(offline_device):
    motion_only = offline_device.track("tiny", wifi_weight=0.0)
    fused = offline_device.track("tiny")
    assert isinstance(fused, DeviceTracker) and fused.n_states == motion_only.n_states > 0
    near_1a = scan({1: -47.0, 2: -71.0, 3: -84.0})
    for tr in (motion_only, fused):
        res = tr.add_scan(near_1a)
        assert res.space == "1-A"
        tr.add_motions(UnitMotion(STAND, 0.0, 2.0, "Straight"))
        assert tr.current.t == 0.0  # a trailing stop may still merge: held back online
        tr.finish()
    # Standing says nothing about where: motion alone stays spread over the building;
    # the scan puts the user in 1-A.
    assert motion_only.current.probability < 0.5
    est = fused.current
    assert (est.floor, est.space) == ("1", "1-A")
    assert est.probability > motion_only.current.probability


def test_wifi_factor_follows_the_localizer(offline_device):
    tr = offline_device.track("tiny", wifi_floor=0.05)
    res = offline_device.localize(scan({7: -52.0, 8: -54.0}))
    factor = tr.wifi_log_factor(res)
    spaces = tr.graph.space.astype(str)
    p_hall = {s: p for b, s, p in res.top_k if b == "tiny"}["2-HALL"]
    assert np.allclose(factor[spaces == "2-HALL"], np.log(p_hall))
    others = ~np.isin(spaces, [s for _, s, _ in res.top_k])
    assert others.any() and np.allclose(factor[others], np.log(0.05))
    unknown = offline_device.localize(scan({99: -40.0}))
    assert tr.wifi_log_factor(unknown) is None


def test_trajectory_at_3_hz_and_state_graph_cached(offline_device):
    tr = offline_device.track("tiny", floor="1")
    tr.add_motions([UnitMotion(STAND, 0.0, 3.0, "Straight")])
    tr.finish()
    rows = tr.trajectory(3.0).rows()
    t = np.array([r[0] for r in rows])
    assert len(rows) >= 9 and np.allclose(np.diff(t), 1 / 3)
    assert {r[3] for r in rows} == {"1"}  # the known floor holds
    cached = list((offline_device.cache.directory / "states").glob("states-*.npz"))
    assert len(cached) == 1  # built once per network version, kept for the next start


def test_bad_parameters_are_refused(offline_device):
    with pytest.raises(ValueError, match="wifi_weight"):
        offline_device.track("tiny", wifi_weight=-1.0)
    with pytest.raises(ValueError, match="wifi_floor"):
        offline_device.track("tiny", wifi_floor=0.0)


def test_device_tracker_defaults_to_the_bends_and_reaches_the_thesis_model(tmp_path):
    from oil.matching.model import MatchConfig
    from oil.matching.states import StateParams, build_state_graph
    from oil.routes.build import build_route_network
    from oil.sim.building import generate_office_building

    b = generate_office_building(seed=1, floors=2, rooms_per_side=3, stairwells=2)
    net = build_route_network(b)
    default = DeviceTracker("B", net, localize=lambda scan: None, cache_dir=tmp_path)
    thesis = DeviceTracker(
        "B",
        net,
        localize=lambda scan: None,
        cache_dir=tmp_path,
        config=MatchConfig.thesis(),
        state_params=StateParams.thesis(),
    )
    assert default.tracker.config.bend_sigma == 1.0
    assert thesis.tracker.config.bend_sigma is None
    n_thesis = build_state_graph(net, StateParams(tolerance_m=1.0)).n_states
    assert default.n_states > thesis.n_states == n_thesis  # bends: more express edges
    assert len(list(tmp_path.glob("states-*.npz"))) == 2  # one cached graph per state model


def test_an_unknown_start_floor_is_named(offline_device):
    # was "prior: no state is compatible with the given start information"
    with pytest.raises(ValueError, match=r"no floor 'nope' in 'tiny'; its floors: \['1', '2'\]"):
        offline_device.track("tiny", floor="nope")


WALK = "Walking,Straight,Flat"


@pytest.mark.parametrize(
    ("motions", "message"),
    [
        ([(10.0, 12.0), (2.0, 4.0)], "motion 1 .* starts before the previous motion ended"),
        ([(2.0, 4.0), (2.0, 4.0)], "motion 1 .* starts before"),  # the same motion twice
        ([(5.0, 3.0)], "motion 0 .* ends before it starts"),
        ([(float("nan"), 4.0)], "motion 0 .* must be finite"),  # was probability 0 everywhere
        ([(0.0, float("inf"))], "motion 0 .* must be finite"),  # was an OverflowError
        ([(0.0, 2.0, float("nan"))], "motion 0 .* yaw_change_deg"),  # "cannot convert NaN"
    ],
)
def test_motions_out_of_order_or_not_finite_are_refused_by_name(offline_device, motions, message):
    tr = offline_device.track("tiny")
    items = [UnitMotion(WALK, *m[:2], "Straight", *m[2:]) for m in motions]
    with pytest.raises(ValueError, match=message):
        tr.add_motions(items)
    # nothing of a refused batch was taken: the walk goes on from its start
    assert tr.tracker.raw_ == [] and tr.add_motions(UnitMotion(STAND, 0.0, 2.0, "Straight"))
    with pytest.raises(ValueError, match="starts before"):
        tr.add_motions(UnitMotion(STAND, 1.0, 3.0, "Straight"))


def test_motions_back_to_back_or_after_a_gap_are_taken(offline_device):
    tr = offline_device.track("tiny")
    tr.add_motions(
        [UnitMotion(WALK, 0.0, 2.0, "Straight"), UnitMotion(STAND, 2.0, 5.0, "Straight")]
    )
    tr.add_motions(UnitMotion(WALK, 600.0, 602.0, "Straight"))  # ten minutes later
    assert tr.finish().t == 602.0 and tr.trajectory().t[-1] == pytest.approx(602.0, abs=0.4)
