import numpy as np
import pytest

from oil.organic.bind_filter import BindFilter
from oil.sim.building import generate_office_building
from oil.sim.devices import THESIS_DEVICES
from oil.sim.organic import (
    POLICIES,
    InProcessSink,
    OrganicSimulation,
    prompting_curves,
    simulate_prompting,
    simulated_organic_binds,
)
from oil.sim.rf import RFModel, place_access_points
from oil.sim.users import SpaceGraph, UserProfile, make_users


@pytest.fixture(scope="module")
def small():
    b = generate_office_building(0, floors=2, rooms_per_side=4)
    return b, RFModel(b, place_access_points(b, seed=0), seed=0)


def test_prompting_reaches_target_and_active_is_best():
    res = prompting_curves(runs=4, size=14, seed=3)
    hits = res["prompts_to_80pct_coverage"]
    assert set(hits) == set(POLICIES)
    assert all(v is not None for v in hits.values())
    assert hits["voronoi_active"] < min(v for k, v in hits.items() if k != "voronoi_active")
    cov = res["policies"]["periodic"]["curve"]["coverage"]
    assert all(np.diff(cov) >= -1e-12)


def test_simulate_prompting_coverage_counts_prompts():
    r = simulate_prompting("periodic", size=8, seed=0)
    assert r.prompts_to_target == len(r.coverage)
    assert r.coverage[-1] >= 0.8
    with pytest.raises(ValueError):
        simulate_prompting("nope")


def test_deployment_runs_and_labels_errors(small):
    b, rf = small
    rng = np.random.default_rng(0)
    users = make_users(
        6, THESIS_DEVICES, rng, share_active=0.5, share_passive=0.5, p_error=0.3, p_walk_away=0.2
    )
    sim = OrganicSimulation(b, rf, users, seed=0, scans_per_bind=4, p_spontaneous=0.1)
    sink = InProcessSink(b, BindFilter(method="contrast"))
    log = sim.run(sink, 40)
    assert len(log) > 5
    assert any(x["erroneous"] for x in log)
    assert all((x["claimed"] != x["space"]) == x["erroneous"] for x in log)
    # the sink's Voronoi sites are exactly the spaces with an accepted bind
    bound = {s for f in sink.floors.values() for s in np.array(f.names)[f.bound]}
    assert bound == sink.store.accepted_spaces()


def test_walker_follows_portals(small):
    b, _ = small
    g = SpaceGraph(b)
    a, z = g.rooms[0], g.rooms[-1]
    path = g.path(a, z)
    assert path[-1] == z
    prev = a
    for s in path:
        assert s in g.adj[prev]
        prev = s
    with pytest.raises(ValueError):
        UserProfile("u", THESIS_DEVICES["N95"], role="boss")


def test_simulated_binds_layout(small):
    b, rf = small
    ob = simulated_organic_binds(b, rf, THESIS_DEVICES, n_binds=30, scans_per_bind=4, seed=1)
    assert ob.vectors.shape == (30, len(rf.aps))
    assert len(ob.test_rssi) == 60 and len(ob.train_rssi) == 60
    assert ob.vectors.max() <= -20


def test_fresh_held_out_scans_do_not_depend_on_the_training_binds(small):
    # Fig. 3-8 across densities needs one test set: with held_out="binds" the test scans are
    # the training binds' own odd scans, so they change with n_binds (and each test scan's
    # room fingerprint holds its own bind and device model, favouring sparse streams)
    b, rf = small
    kw = {"scans_per_bind": 4, "seed": 3}
    own = [simulated_organic_binds(b, rf, THESIS_DEVICES, n_binds=n, **kw) for n in (6, 20)]
    fresh = [
        simulated_organic_binds(b, rf, THESIS_DEVICES, n_binds=n, held_out="fresh", **kw)
        for n in (6, 20)
    ]
    assert len(own[0].test_rssi) != len(own[1].test_rssi)
    np.testing.assert_array_equal(fresh[0].test_rssi, fresh[1].test_rssi)
    np.testing.assert_array_equal(fresh[0].test_space, fresh[1].test_space)
    rooms = len(fresh[0].space_names)
    assert len(fresh[0].test_rssi) == 2 * rooms * 2  # 2 binds per room, 2 of 4 scans each
    np.testing.assert_array_equal(np.bincount(fresh[0].test_space, minlength=rooms), 4)
    for o, f in zip(own, fresh, strict=True):  # the training binds are the same in both modes
        np.testing.assert_array_equal(o.vectors, f.vectors)
        np.testing.assert_array_equal(o.train_rssi, f.train_rssi)
    with pytest.raises(ValueError, match="held_out"):
        simulated_organic_binds(b, rf, THESIS_DEVICES, n_binds=2, held_out="train")
