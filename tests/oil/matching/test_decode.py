"""Sparse decoders against a hand-checked five-state HMM and brute-force enumeration."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy import sparse

from oil.matching.decode import (
    OnlineDecoder,
    fixed_lag,
    forward,
    forward_backward,
    k_best,
    prepare,
    viterbi,
)

LOG = np.log


def chain5() -> tuple[np.ndarray, sparse.csr_matrix, np.ndarray]:
    """Five states on a line: stay or step right (1/2 each), state 4 absorbing.

    Emissions favour 0, then 2 (but 0 -> 2 is not a move, so 1), then 2, then 3 over 2.
    Best path by hand: 0 -> 1 -> 2 -> 3; the runner-up ends in 2 instead (0.40 vs 0.50).
    """
    rows, cols, p = [], [], []
    for i in range(4):
        rows += [i, i]
        cols += [i, i + 1]
        p += [0.5, 0.5]
    rows.append(4)
    cols.append(4)
    p.append(1.0)
    trans = sparse.csr_matrix((LOG(p), (rows, cols)), shape=(5, 5))
    emis = np.array(
        [
            [0.90, 0.05, 0.02, 0.02, 0.01],
            [0.10, 0.40, 0.45, 0.04, 0.01],
            [0.05, 0.10, 0.80, 0.04, 0.01],
            [0.01, 0.04, 0.40, 0.50, 0.05],
        ]
    )
    return np.full(5, LOG(0.2)), trans, LOG(emis)


def brute_force(log_prior, log_trans, log_emis):
    """Every path's joint log-probability (dense), for small N and T."""
    dense = np.full(log_trans.shape, -np.inf)
    coo = log_trans.tocoo()
    dense[coo.row, coo.col] = coo.data
    n_t, n = log_emis.shape
    paths = np.array(list(itertools.product(range(n), repeat=n_t)))
    score = log_prior[paths[:, 0]] + log_emis[0, paths[:, 0]]
    for t in range(1, n_t):
        score = score + dense[paths[:, t - 1], paths[:, t]] + log_emis[t, paths[:, t]]
    return paths, score


def random_hmm(rng, n=4, n_t=5, density=0.5, dead_end=0.2):
    """A random sparse HMM whose rows sum to 1 - dead_end (the dead-end state's share)."""
    mask = rng.random((n, n)) < density
    mask[np.arange(n), rng.integers(0, n, n)] = True  # every row has a move
    w = np.where(mask, rng.random((n, n)) + 0.1, 0.0)
    w = w / w.sum(1, keepdims=True) * (1 - dead_end)
    r, c = np.nonzero(mask)
    trans = sparse.csr_matrix((LOG(w[r, c]), (r, c)), shape=(n, n))
    emis = LOG(rng.random((n_t, n)) + 1e-3)
    emis[rng.random((n_t, n)) < 0.15] = -np.inf  # some impossible states
    prior = LOG(rng.dirichlet(np.ones(n)))
    return prior, trans, emis


def test_viterbi_five_state_known_path():
    prior, trans, emis = chain5()
    res = viterbi(prior, trans, emis)
    assert res.states.tolist() == [0, 1, 2, 3]
    expected = LOG(0.2 * 0.9 * 0.5 * 0.40 * 0.5 * 0.80 * 0.5 * 0.50)
    assert res.log_score == pytest.approx(expected)


def test_viterbi_matches_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(20):
        prior, trans, emis = random_hmm(rng)
        paths, score = brute_force(prior, trans, emis)
        res = viterbi(prior, trans, emis)
        best = float(np.max(score))
        assert res.log_score == pytest.approx(best)
        if np.isfinite(best):
            i = np.flatnonzero(np.isclose(score, best))
            assert any((paths[j] == res.states).all() for j in i)


def test_explicit_zero_log_probability_is_a_move():
    trans = sparse.csr_matrix(([0.0, 0.0], ([0, 1], [1, 0])), shape=(2, 2))
    emis = np.zeros((3, 2))
    res = viterbi(np.array([0.0, -np.inf]), trans, emis)
    assert res.states.tolist() == [0, 1, 0]
    assert res.log_score == 0.0


def test_no_compatible_path_is_a_result():
    prior, trans, emis = chain5()
    emis = emis.copy()
    emis[2, :] = -np.inf
    res = viterbi(prior, trans, emis)
    assert res.log_score == -np.inf
    assert (res.states == -1).all()


def test_forward_and_smoothing_match_brute_force():
    rng = np.random.default_rng(5)
    for _ in range(10):
        prior, trans, emis = random_hmm(rng)
        paths, score = brute_force(prior, trans, emis)
        if not np.isfinite(score).any():
            continue
        w = np.exp(score - score.max())
        n_t, n = emis.shape
        smooth = np.array([np.bincount(paths[:, t], w, n) / w.sum() for t in range(n_t)])
        np.testing.assert_allclose(forward_backward(prior, trans, emis), smooth, atol=1e-10)
        alphas, loglik = forward(prior, trans, emis)
        assert loglik == pytest.approx(np.log(np.exp(score).sum()))
        # filtered at t = smoothed of the truncated problem
        for t in range(n_t):
            p2, s2 = brute_force(prior, trans, emis[: t + 1])
            w2 = np.exp(s2 - s2.max())
            np.testing.assert_allclose(alphas[t], np.bincount(p2[:, t], w2, n) / w2.sum())


def test_fixed_lag_between_filter_and_smoother():
    rng = np.random.default_rng(11)
    prior, trans, emis = random_hmm(rng, n=4, n_t=6, dead_end=0.0)
    emis[np.isinf(emis)] = LOG(1e-3)
    alphas, _ = forward(prior, trans, emis)
    np.testing.assert_allclose(fixed_lag(prior, trans, emis, lag=0), alphas)
    np.testing.assert_allclose(
        fixed_lag(prior, trans, emis, lag=5), forward_backward(prior, trans, emis), atol=1e-12
    )
    lag2 = fixed_lag(prior, trans, emis, lag=2)
    paths, score = brute_force(prior, trans, emis[:4])  # t=1 sees z_1..z_4 (indices 0..3)
    w = np.exp(score - score.max())
    np.testing.assert_allclose(lag2[1], np.bincount(paths[:, 1], w, 4) / w.sum(), atol=1e-12)


def test_k_best_matches_brute_force_order():
    rng = np.random.default_rng(8)
    for _ in range(10):
        prior, trans, emis = random_hmm(rng)
        paths, score = brute_force(prior, trans, emis)
        order = np.argsort(-score, kind="stable")
        finite = np.isfinite(score[order])
        res = k_best(prior, trans, emis, k=4)
        expect = score[order][finite][:4]
        assert [r.log_score for r in res] == pytest.approx(expect.tolist())
        assert len({tuple(r.states) for r in res}) == len(res)  # distinct paths
        for r in res:  # each returned path really has its score
            j = np.flatnonzero((paths == r.states).all(1))[0]
            assert score[j] == pytest.approx(r.log_score)
        if len(res) > 1:
            assert res[0].gap == pytest.approx(expect[0] - expect[1])


def test_k_best_five_state_gap():
    prior, trans, emis = chain5()
    res = k_best(prior, trans, emis, k=2)
    assert res[0].states.tolist() == [0, 1, 2, 3]
    # runner-up: 0 -> 1 -> 2 -> 2 (0.40 instead of 0.50 at the end)
    assert res[1].states.tolist() == [0, 1, 2, 2]
    assert res[0].gap == pytest.approx(LOG(0.50 / 0.40))


def test_online_decoder_equals_batch():
    rng = np.random.default_rng(2)
    prior, trans, emis = random_hmm(rng, n=5, n_t=6, dead_end=0.1)
    emis[np.isinf(emis)] = LOG(1e-4)
    dec = OnlineDecoder(trans, prior)
    alphas, _ = forward(prior, trans, emis)
    for t in range(len(emis)):
        post = dec.step(emis[t])
        np.testing.assert_allclose(post, alphas[t])
        batch = viterbi(prior, trans, emis[: t + 1])
        online = dec.best_path()
        assert online.states.tolist() == batch.states.tolist()
        assert online.log_score == pytest.approx(batch.log_score)
    assert dec.log_likelihood == pytest.approx(forward(prior, trans, emis)[1])


def test_per_step_transitions():
    prior, trans, emis = chain5()
    stay = sparse.csr_matrix((np.zeros(5), (np.arange(5), np.arange(5))), shape=(5, 5))
    steps = [trans, prepare(stay), trans]
    res = viterbi(prior, steps, emis)
    paths, score = brute_force(prior, trans, emis)
    ok = paths[:, 1] == paths[:, 2]  # the second move must stay
    stay_pen = np.where(ok, LOG(2.0), -np.inf)  # 'stay' has p = 1, not 1/2
    best = np.argmax(score + stay_pen)
    assert res.states.tolist() == paths[best].tolist()
    dec = OnlineDecoder(trans, prior)
    for t in range(4):
        dec.step(emis[t], log_trans=None if t != 2 else stay)
    assert dec.best_path().states.tolist() == res.states.tolist()


def test_prepare_memory_proportional_to_nnz():
    n = 1000
    r = np.arange(n)
    trans = sparse.csr_matrix((np.zeros(2 * n), (np.r_[r, r], np.r_[r, (r + 1) % n])), (n, n))
    tr = prepare(trans)
    assert tr.nnz == 2 * n
    assert tr.nbytes <= 2 * n * (4 + 8 + 4) + (n + 1) * 8 + 2 * n * 8


def test_shape_errors():
    prior, trans, emis = chain5()
    with pytest.raises(ValueError):
        viterbi(prior[:4], trans, emis)
    with pytest.raises(ValueError):
        viterbi(prior, [trans], emis)  # needs T-1 = 3 matrices
    with pytest.raises(TypeError):
        prepare(np.zeros((5, 5)))


def test_compiled_and_numpy_steps_agree():
    from oil.matching.decode import maxplus_step

    rng = np.random.default_rng(4)
    prior, trans, emis = random_hmm(rng, n=30, n_t=2, density=0.2)
    tr = prepare(trans)
    delta = prior + emis[0]
    a, ba = maxplus_step(tr, delta, accelerated=True)
    b, bb = maxplus_step(tr, delta, accelerated=False)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ba[np.isfinite(a)], bb[np.isfinite(b)])


def test_beam_step_equals_full_step_on_the_active_set():
    rng = np.random.default_rng(6)
    prior, trans, emis = random_hmm(rng, n=60, n_t=8, density=0.1, dead_end=0.1)
    emis[np.isinf(emis)] = LOG(1e-4)
    emis[0, 10:] = -np.inf  # few states start: the active set is small
    for accelerated in (True, False):
        exact = OnlineDecoder(trans, prior, accelerated=accelerated)
        beamed = OnlineDecoder(trans, prior, beam=1e6, accelerated=accelerated)  # keeps all
        for t in range(len(emis)):
            np.testing.assert_allclose(beamed.step(emis[t]), exact.step(emis[t]), atol=1e-6)
        assert beamed.best_path().states.tolist() == exact.best_path().states.tolist()


# --- numpy's block step == the compiled step == a dense decoder ------------------------------


def grouped_hmm(seed: int, g: int, n_single: int, n_t: int, density: float, shared=False):
    """A random HMM whose first 8 g states are groups of eight (as node-states): dense-ish
    blocks between groups, rows into and out of groups, and single-to-single entries;
    ``shared``: every group's own block is one table (as turning on the spot)."""
    rng = np.random.default_rng(seed)
    n = 8 * g + n_single
    mask = rng.random((n, n)) < density
    for k in range(g):  # a mostly full diagonal block per group (turns on the spot)
        mask[8 * k : 8 * k + 8, 8 * k : 8 * k + 8] |= rng.random((8, 8)) < 0.9
    mask[np.arange(n), rng.integers(0, n, n)] = True
    w = np.where(mask, rng.random((n, n)) + 0.05, 0.0)
    w = w / w.sum(1, keepdims=True) * rng.uniform(0.5, 1.0, (n, 1))  # dead-end share
    if shared and g:
        block = np.where(rng.random((8, 8)) < 0.9, rng.random((8, 8)) + 0.05, 0.0)
        block = block / block.sum(1, keepdims=True).clip(1e-9) * 0.5
        w *= 0.5
        mask[: 8 * g, : 8 * g] = False  # groups move to other groups through single states
        w[: 8 * g, : 8 * g] = 0.0
        for k in range(g):
            w[8 * k : 8 * k + 8, 8 * k : 8 * k + 8] = block
            mask[8 * k : 8 * k + 8, 8 * k : 8 * k + 8] = block > 0
    r, c = np.nonzero(mask)
    trans = sparse.csr_matrix((LOG(w[r, c]), (r, c)), shape=(n, n))
    emis = LOG(rng.random((n_t, n)) + 1e-3)
    emis[rng.random((n_t, n)) < 0.2] = -np.inf
    emis[:, rng.integers(0, n)] = 0.0  # one state always possible
    prior = LOG(rng.dirichlet(np.ones(n)))
    return prior, trans, emis


def dense_decode(prior, trans, emis):
    """Dense float64 Viterbi score and scaled forward filter (the brute-force reference)."""
    d = np.full(trans.shape, -np.inf)
    coo = trans.tocoo()
    d[coo.row, coo.col] = coo.data
    p = np.exp(d)
    delta = prior + emis[0]
    alpha = np.exp(prior) * np.exp(emis[0])
    alphas = [alpha / alpha.sum()]
    for t in range(1, len(emis)):
        delta = (delta[:, None] + d).max(0) + emis[t]
        alpha = (alphas[-1] @ p) * np.exp(emis[t])
        alphas.append(alpha / alpha.sum() if alpha.sum() > 0 else alpha)
    return float(delta.max()), np.array(alphas)


def path_score(prior, trans, emis, states):
    d = trans.toarray()
    mask = np.zeros(trans.shape, bool)
    coo = trans.tocoo()
    mask[coo.row, coo.col] = True
    s = prior[states[0]] + emis[0, states[0]]
    for t in range(1, len(states)):
        a, b = states[t - 1], states[t]
        s += (d[a, b] if mask[a, b] else -np.inf) + emis[t, b]
    return float(s)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    g=st.integers(0, 3),
    n_single=st.integers(1, 12),
    n_t=st.integers(1, 7),
    density=st.floats(0.02, 0.4),
    shared=st.booleans(),
)
# A log-likelihood near zero (-8.6e-4): the float32 filter's absolute error, not a relative one.
@example(seed=2147483646, g=0, n_single=1, n_t=2, density=0.25, shared=False)
def test_block_step_equals_compiled_and_dense(seed, g, n_single, n_t, density, shared):
    prior, trans, emis = grouped_hmm(seed, g, n_single, n_t, density, shared)
    best, alphas = dense_decode(prior, trans, emis)
    tr = prepare(trans, grouped=8 * g)
    for accelerated in (False, True):
        dec = OnlineDecoder(tr, prior, accelerated=accelerated)
        for t in range(n_t):
            np.testing.assert_allclose(dec.step(emis[t]), alphas[t], atol=2e-5)
        res = dec.best_path()
        if not np.isfinite(best):
            assert res.log_score == -np.inf
            continue
        assert res.log_score == pytest.approx(best, rel=1e-5, abs=1e-4)
        assert path_score(prior, trans, emis, res.states) == pytest.approx(best, rel=1e-5, abs=1e-4)
        ll = forward(prior, trans, emis)[1]
        assert dec.log_likelihood == pytest.approx(ll, rel=1e-5, abs=1e-6)


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    g=st.integers(0, 3),
    n_single=st.integers(1, 12),
    bucket_cost=st.sampled_from([0, 4, 8192]),
    chunk=st.sampled_from([1, 16, 32768]),
    shared=st.booleans(),
)
def test_block_form_holds_every_entry(seed, g, n_single, bucket_cost, chunk, shared):
    import oil.matching.decode as dec
    from oil.matching.decode import _blocks_step

    _, trans, _ = grouped_hmm(seed, g, n_single, 1, 0.2, shared)
    saved = dec._BUCKET_COST, dec._CHUNK
    dec._BUCKET_COST, dec._CHUNK = bucket_cost, chunk  # cheap buckets, small pieces: many
    try:
        tr = prepare(trans, grouped=8 * g)
        _ = tr.blocks
    finally:
        dec._BUCKET_COST, dec._CHUNK = saved
    if shared and g:  # one table for every group's own block: the matrix product
        assert tr.blocks.shared is not None
    n = tr.n
    dense = np.full((n, n), -np.inf, np.float32)
    coo = trans.tocoo()
    dense[coo.row, coo.col] = coo.data
    for i in range(n):  # unit vectors read out row i of the max-plus and sum-product steps
        delta = np.full(n, -np.inf, np.float32)
        delta[i] = 0.0
        alpha = np.zeros(n, np.float32)
        alpha[i] = 1.0
        best, mass = _blocks_step(tr.blocks, delta, alpha)
        np.testing.assert_array_equal(best, dense[i])
        np.testing.assert_allclose(mass, np.exp(dense[i]), rtol=1e-6)


def test_beam_numpy_equals_compiled_when_it_prunes():
    prior, trans, emis = grouped_hmm(8, 3, 40, 10, 0.05)
    emis[0, 5:] = -np.inf  # a narrow start: the active set stays under 30 %
    tr = prepare(trans, grouped=24)
    a = OnlineDecoder(tr, prior, beam=8.0, accelerated=False)
    b = OnlineDecoder(tr, prior, beam=8.0, accelerated=True)
    for t in range(len(emis)):
        np.testing.assert_allclose(a.step(emis[t]), b.step(emis[t]), atol=1e-5)
    assert a.best_path().log_score == pytest.approx(b.best_path().log_score, rel=1e-5)


def test_tracker_numpy_path_equals_compiled_on_simulated_walks(monkeypatch):
    """The device's numpy path and the compiled one track real model walks alike: the same
    Viterbi paths, scores and filtered posteriors, beam included."""
    import oil.matching.decode as dec
    from oil.eval.matching_sim import SimConfig, simulate_walks
    from oil.matching.model import MatchModel
    from oil.matching.states import build_state_graph
    from oil.matching.tracker import OnlineTracker
    from oil.routes.build import build_route_network
    from oil.sim.building import generate_office_building

    net = build_route_network(generate_office_building(seed=1, floors=2, rooms_per_side=3))
    g = build_state_graph(net)
    model = MatchModel(g)
    walks = simulate_walks(net, 3, seed=4, cfg=SimConfig(duration_s=60.0))

    def track(walk):
        tr = OnlineTracker(g, model=model)
        posts = []
        for m in walk.motions:
            tr.update(m)
            posts.append(tr.posterior.astype(float))
        tr.flush()
        return tr.best_path(), tr._dec.best_path().log_score, np.array(posts)

    compiled = [track(w) for w in walks]
    monkeypatch.setattr(dec, "_kernel", None)
    monkeypatch.setattr(dec, "_active_kernel", None)
    for w, (path, score, posts) in zip(walks, compiled, strict=True):
        p2, s2, posts2 = track(w)
        assert s2 == pytest.approx(score, rel=1e-5, abs=1e-3)
        assert p2.tolist() == path.tolist()
        np.testing.assert_allclose(posts2, posts, atol=1e-4)


def test_beam_over_states_without_moves_is_no_match_not_an_error():
    n = 20
    r = np.arange(1, n)  # every state but 0 moves on; state 0 has no out-move
    trans = sparse.csr_matrix((np.zeros(n - 1), (r, (r + 1) % n)), shape=(n, n))
    emis = np.full((2, n), -np.inf)
    emis[0, 0] = 0.0  # only state 0 at first: the active set is {0}
    emis[1, :] = 0.0
    for accelerated in (True, False):
        dec = OnlineDecoder(trans, np.zeros(n), beam=5.0, accelerated=accelerated)
        dec.step(emis[0])
        post = dec.step(emis[1])
        assert not post.any() and dec.log_likelihood == -np.inf
        assert dec.best_path().log_score == -np.inf


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    g=st.integers(0, 3),
    n_single=st.integers(1, 12),
    density=st.floats(0.02, 0.4),
    shared=st.booleans(),
)
def test_numpy_beam_scatter_equals_the_masked_full_step(seed, g, n_single, density, shared):
    """numpy's beam step over the active sources' moves only (a scatter) gives exactly the
    Viterbi scores of the full step with the other sources masked, and the same filter up
    to float32 rounding."""
    import oil.matching.decode as dec

    prior, trans, emis = grouped_hmm(seed, g, n_single, 6, density, shared)
    emis[0, rng_pick(seed, len(prior))] = -np.inf  # a narrow start: the beam prunes
    tr = prepare(trans, grouped=8 * g)
    runs = []
    for share in (np.inf, 0.0):  # always scatter; never (mask and run the full step)
        saved = dec._SCATTER_SHARE
        dec._SCATTER_SHARE = share
        try:
            d = OnlineDecoder(tr, prior, beam=3.0, accelerated=False)
            posts = [d.step(e).copy() for e in emis]
            runs.append((posts, d._delta.copy(), d.best_path(), d.log_likelihood))
        finally:
            dec._SCATTER_SHARE = saved
    (pa, da, ra, la), (pb, db, rb, lb) = runs
    np.testing.assert_array_equal(da, db)  # max-plus: the same float32 maxima
    np.testing.assert_allclose(np.array(pa), np.array(pb), rtol=1e-5, atol=1e-7)
    assert la == pytest.approx(lb, rel=1e-6, abs=1e-6)
    assert ra.log_score == rb.log_score or (np.isnan(ra.log_score) and np.isnan(rb.log_score))
    assert ra.states.tolist() == rb.states.tolist()


def rng_pick(seed: int, n: int) -> np.ndarray:
    """All but a few states (the ones that stay possible at the start)."""
    keep = np.random.default_rng(seed + 1).choice(n, size=max(1, n // 6), replace=False)
    return np.setdiff1d(np.arange(n), keep)


def test_beam_probability_threshold_in_float32_is_the_float64_comparison():
    """The beam compares float32 filtered mass with exp(-beam) without a float64 copy:
    the same answer as the float64 comparison, also next to the threshold."""
    import math

    from oil.matching.decode import _floor_to

    for beam in (60.0, 8.0, 3.0, 0.5):
        t = math.exp(-beam)
        y = np.float32(t)
        near = np.array([np.nextafter(y, np.float32(k)) for k in (0, 1)] + [y], np.float32)
        np.testing.assert_array_equal(near > _floor_to(near.dtype, t), near.astype(float) > t)


# --- the reset: a rank-1 jump added to the sparse recursions --------------------------------


def _dense_reset(log_trans, reset, log_reset, n_t):
    """(T-1) dense matrices (1 - rho) P + rho 1 r_t^T: the reset as a full transition."""
    dense = np.zeros(log_trans.shape)
    coo = log_trans.tocoo()
    dense[coo.row, coo.col] = np.exp(coo.data)
    n = dense.shape[0]
    lr = np.zeros((n_t, n)) if log_reset is None else np.broadcast_to(log_reset, (n_t, n))
    r = np.exp(lr - lr.max(axis=1, keepdims=True))
    r /= r.sum(axis=1, keepdims=True)
    return [(1 - reset) * dense + reset * np.outer(np.ones(n), r[t]) for t in range(1, n_t)]


def _dense_smoother(prior, mats, emis):
    """Unscaled dense forward-backward: filtered, smoothed and log-likelihood."""
    e = np.exp(emis)
    a = [np.exp(prior) * e[0]]
    for t, m in enumerate(mats, start=1):
        a.append((m.T @ a[-1]) * e[t])
    b = [np.ones(len(prior))]
    for t in range(len(mats) - 1, -1, -1):
        b.insert(0, mats[t] @ (b[0] * e[t + 1]))
    alphas = np.array([x / x.sum() for x in a])
    post = np.array([x * y / (x * y).sum() for x, y in zip(a, b, strict=True)])
    return alphas, post, float(np.log(a[-1].sum()))


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    reset=st.sampled_from([1e-4, 0.01, 0.2, 0.7]),
    kind=st.sampled_from(["uniform", "vector", "per_step"]),
)
def test_reset_forward_backward_equal_the_dense_reference(seed, reset, kind):
    rng = np.random.default_rng(seed)
    n, n_t = 5, 6
    prior, trans, emis = random_hmm(rng, n=n, n_t=n_t, density=0.3)
    emis[emis == -np.inf] = np.log(1e-3)  # keep every step possible for the dense sums
    log_reset = {
        "uniform": None,
        "vector": LOG(rng.random(n) + 0.05),
        "per_step": LOG(rng.random((n_t, n)) + 0.05),
    }[kind]
    mats = _dense_reset(trans, reset, log_reset, n_t)
    alphas_ref, post_ref, ll_ref = _dense_smoother(prior, mats, emis)
    alphas, ll = forward(prior, trans, emis, reset=reset, log_reset=log_reset)
    np.testing.assert_allclose(alphas, alphas_ref, rtol=1e-9, atol=1e-12)
    assert ll == pytest.approx(ll_ref, rel=1e-9)
    post = forward_backward(prior, trans, emis, reset=reset, log_reset=log_reset)
    np.testing.assert_allclose(post, post_ref, rtol=1e-9, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), reset=st.sampled_from([1e-3, 0.05, 0.5]))
def test_reset_viterbi_equals_brute_force_over_the_dense_transition(seed, reset):
    rng = np.random.default_rng(seed)
    n, n_t = 4, 5
    prior, trans, emis = random_hmm(rng, n=n, n_t=n_t, density=0.3)
    log_reset = LOG(rng.random((n_t, n)) + 0.05)
    mats = _dense_reset(trans, reset, log_reset, n_t)
    paths = np.array(list(itertools.product(range(n), repeat=n_t)))
    with np.errstate(divide="ignore"):
        score = prior[paths[:, 0]] + emis[0, paths[:, 0]]
        for t in range(1, n_t):
            score = score + LOG(mats[t - 1][paths[:, t - 1], paths[:, t]]) + emis[t, paths[:, t]]
    res = viterbi(prior, trans, emis, reset=reset, log_reset=log_reset)
    best = float(score.max())
    assert res.log_score == pytest.approx(best, rel=1e-9)
    if np.isfinite(best):
        hit = np.flatnonzero(np.isclose(score, best, rtol=1e-9))
        assert any((paths[j] == res.states).all() for j in hit)


def test_reset_leaves_a_basin_the_sparse_moves_cannot():
    """Two states that only stay put; the observations switch: without a reset the filter
    keeps its first state, with one it follows the evidence."""
    trans = sparse.csr_matrix((np.zeros(2), ([0, 1], [0, 1])), shape=(2, 2))
    emis = LOG([[0.99, 0.01]] * 10 + [[0.1, 0.9]] * 6)
    prior = LOG([0.5, 0.5])
    stuck, _ = forward(prior, trans, emis)
    moved, _ = forward(prior, trans, emis, reset=0.01)
    assert stuck[-1, 0] > 0.99 and moved[-1, 1] > 0.99
    smooth = forward_backward(prior, trans, emis, reset=0.01)
    assert (smooth[:10, 0] > 0.99).all() and (smooth[-4:, 1] > 0.99).all()
    assert viterbi(prior, trans, emis).states.tolist() == [0] * 16  # no move: one state
    assert viterbi(prior, trans, emis, reset=0.01).states.tolist() == [0] * 10 + [1] * 6


def test_reset_zero_is_bit_identical_and_bad_values_are_refused():
    rng = np.random.default_rng(11)
    prior, trans, emis = random_hmm(rng, n=6, n_t=7)
    steps = [trans] * 6
    a0, l0 = forward(prior, steps, emis)
    a1, l1 = forward(prior, steps, emis, reset=0.0, log_reset=np.zeros(6))
    assert np.array_equal(a0, a1) and l0 == l1
    p0 = forward_backward(prior, steps, emis)
    assert np.array_equal(p0, forward_backward(prior, steps, emis, reset=0.0))
    v0, v1 = viterbi(prior, trans, emis), viterbi(prior, trans, emis, reset=0.0)
    assert np.array_equal(v0.states, v1.states) and v0.log_score == v1.log_score
    for bad in (-0.1, 1.0):
        with pytest.raises(ValueError, match="reset"):
            forward(prior, trans, emis, reset=bad)
    with pytest.raises(ValueError, match="log_reset"):
        forward_backward(prior, trans, emis, reset=0.1, log_reset=np.zeros(5))
