"""WiFi fusion with per-room fingerprints on a small generated building."""

from __future__ import annotations

import numpy as np
import pytest

from oil.localize.naive_bayes import NaiveBayesLocalizer
from oil.matching.model import Observation
from oil.matching.room_wifi import RoomWiFi
from oil.matching.states import build_state_graph
from oil.routes.build import build_route_network
from oil.sim.building import generate_office_building
from oil.sim.devices import THESIS_DEVICES
from oil.sim.rf import RFModel, place_access_points
from oil.sim.walk_wifi import room_fingerprints, scans_along


@pytest.fixture(scope="module")
def setup():
    b = generate_office_building(seed=1, floors=2, rooms_per_side=3, stairwells=1)
    net = build_route_network(b)
    g = build_state_graph(net)
    rf = RFModel(b, place_access_points(b, per_floor=3, seed=0), seed=0)
    rb = room_fingerprints(b, rf, THESIS_DEVICES, binds_per_space=3, scans_per_bind=6)
    wifi = RoomWiFi(g, NaiveBayesLocalizer().fit(rb.db))
    return b, net, g, rf, rb, wifi


def test_bind_fingerprints_cover_the_rooms(setup):
    _, _, _, _, rb, _ = setup
    assert rb.n_binds == 3 * rb.rooms and rb.n_erroneous == 0
    assert rb.rooms_bound >= 0.8 * rb.rooms
    assert len(rb.held_out_scans) == len(rb.held_out_rooms) > 0


def test_scans_favour_the_true_floor(setup):
    _, net, g, rf, _, wifi = setup
    rng = np.random.default_rng(4)
    for level in (0, 1):
        node = int(np.flatnonzero((net.level == level) & (net.kind == "interior"))[0])
        t = np.arange(0.0, 12.0, 1 / 3)
        xy = np.repeat(net.xy[node][None], len(t), axis=0)
        scans = scans_along(t, xy, np.full(len(t), level), rf, THESIS_DEVICES["X61"], rng)
        assert len(scans) >= 3
        f = sum(wifi.state_factor(wifi.space_factor(s), 1.0) for _, s in scans)
        on = g.level == level
        assert np.max(f[on]) > np.max(f[~on]) and np.median(f[on]) > np.median(f[~on])


def test_fractions_along_an_edge(setup):
    _, _, g, _, _, wifi = setup
    e = int(np.flatnonzero(g.is_edge & (g.vkind == "") & (g.length > 3))[0])
    rooms = wifi._room_at[:, e]
    ids = wifi.localizer.arrays_.space_ids
    src_space, dst_space = g.node_space[g.src_node[e]], g.node_space[g.dst_node[e]]
    assert ids[rooms[0]] == src_space and ids[rooms[-1]] == dst_space
    f = np.zeros(len(ids))
    f[rooms[0]] = -5.0
    o = Observation("walk", 10.0, 14.0)
    assert wifi.timed({}, 10.0)(o).shape == (g.n_states,)
    assert wifi.state_factor(f, 0.0)[e] == -5.0 and wifi.state_factor(f, 1.0)[e] == (
        -5.0 if rooms[-1] == rooms[0] else 0.0
    )


def test_temperature_fit(setup):
    _, _, _, _, rb, wifi = setup
    t = wifi.fit_temperature(rb.held_out_scans, rb.held_out_rooms)
    assert 0.5 <= t <= 64.0 and wifi.temperature == t
    with pytest.raises(ValueError):
        wifi.fit_temperature([{}], ["no such room"])
