"""The per-AP log-distance prior of the cell fingerprints (thesis Eq. 2.1)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import sparse

from oil.fingerprint.cells import CellFingerprints, PlacedScans, RouteCells, fit_cell_fingerprints
from oil.fingerprint.path_loss import SLOPE_RANGE, PathLossPrior, _lattice, fit_path_loss


def _grid(nx: int, ny: int, step: float = 2.0) -> np.ndarray:
    g = np.stack(np.meshgrid(np.arange(nx) * step, np.arange(ny) * step), -1)
    return g.reshape(-1, 2).astype(float)


def _field(xy: np.ndarray, src: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(xy[:, None, :] - src[None, :, :], axis=2)
    return np.maximum(a[None, :] + b[None, :] * np.log10(d + 1.0), 0.0)


def _reference(xy, local, weight, min_weight=0.3, grid=2.0, radius=20.0, min_cells=6):
    """One AP at a time, as the module doc describes the fit (the test's oracle)."""
    _, first = np.unique(np.round(xy / grid), axis=0, return_index=True)
    obs = np.sort(first[weight[first] > min_weight])
    out = []
    for j in range(local.shape[1]):
        v = local[obs, j]
        ok = v > 0
        if ok.sum() < min_cells:
            out.append(None)
            continue
        peak = xy[obs][ok][np.argmax(v[ok])]
        near = ((xy[obs] - peak) ** 2).sum(axis=1) < (2 * radius) ** 2  # heard or not
        p, val, w = xy[obs][near], v[near], weight[obs][near]
        best = None
        for cand in (peak + _lattice(radius, 4.0), None):
            if cand is None:
                cand = best[0] + _lattice(2.0, 1.0, square=True)
            fits = []
            for c in cand:
                g = np.log10(np.linalg.norm(p - c, axis=1) + 1.0)
                gm, vm = np.average(g, weights=w), np.average(val, weights=w)
                var = np.sum(w * (g - gm) ** 2)
                b = np.clip(np.sum(w * (g - gm) * (val - vm)) / max(var, 1e-12), *SLOPE_RANGE)
                a = vm - b * gm
                fits.append((np.sum(w * (val - a - b * g) ** 2), c, a, b))
            k = int(np.argmin([f[0] for f in fits]))
            best = fits[k][1:]
        out.append(best)
    return out


def test_fit_recovers_sources_levels_and_slopes():
    xy = _grid(20, 12)
    src = np.array([[10.0, 6.0], [30.0, 14.0], [4.0, 20.0]])
    a, b = np.array([70.0, 60.0, 55.0]), np.array([-25.0, -30.0, -20.0])
    pl = fit_path_loss(xy, _field(xy, src, a, b), np.ones(len(xy)))
    assert pl.fitted.all()
    assert np.allclose(pl.source, src, atol=1e-6)
    assert np.allclose(pl.intercept, a, atol=1e-2) and np.allclose(pl.slope, b, atol=1e-2)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 9))
def test_the_batched_fit_equals_one_ap_at_a_time(seed, chunk):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 40, (150, 2))
    n_aps = 7
    src = rng.uniform(0, 40, (n_aps, 2))
    local = _field(xy, src, rng.uniform(40, 80, n_aps), rng.uniform(-45, -10, n_aps))
    local += rng.normal(0, 3, local.shape)
    local[rng.random(local.shape) < 0.3] = 0.0  # missed readings
    local[:, 0] = 0.0  # never heard: not fitted
    local[:, 1] = np.where(np.arange(len(xy)) < 3, 20.0, 0.0)  # too few cells
    local = np.maximum(local, 0.0)
    weight = rng.uniform(0, 2, len(xy))
    pl = fit_path_loss(xy, local, weight, chunk=chunk)
    ref = _reference(xy, local, weight)
    assert pl.fitted.tolist() == [r is not None for r in ref]
    for j, r in enumerate(ref):
        if r is None:
            continue
        assert np.allclose(pl.source[j], np.round(r[0], 2), atol=1e-9)
        assert pl.intercept[j] == pytest.approx(r[1], abs=1e-3)
        assert pl.slope[j] == pytest.approx(r[2], abs=1e-3)


def _cells(xy: np.ndarray) -> RouteCells:
    n = len(xy)
    return RouteCells("F1", xy, np.zeros(n, int), np.zeros(n), np.array(["A"] * n, dtype=object),
                      sparse.csr_matrix((n, n), dtype=bool), 2.0)  # fmt: skip


def _survey(xy_cells: np.ndarray, src: np.ndarray, upto: float) -> PlacedScans:
    """Scans along y = 6 for x < ``upto``: the survey covers the west of the floor only."""
    sx = np.stack([np.arange(0.0, upto, 1.0), np.full(int(np.ceil(upto)), 6.0)], -1)
    v = _field(sx, src, np.array([70.0, 65.0]), np.array([-25.0, -30.0]))
    return PlacedScans(("a", "b"), sparse.csr_matrix(v.astype(np.float32)), sx,
                       np.zeros(len(sx), int))  # fmt: skip


def test_far_cells_shrink_towards_the_path_loss_prediction_not_the_floor_mean():
    xy = _grid(30, 7)  # 60 x 14 m
    src = np.array([[8.0, 6.0], [20.0, 2.0]])
    placed = _survey(xy, src, 30.0)
    plain = fit_cell_fingerprints(_cells(xy), placed, bandwidth=1.5, prior_weight=0.5)
    fp = fit_cell_fingerprints(_cells(xy), placed, bandwidth=1.5, prior_weight=0.5,
                               prior="path_loss")  # fmt: skip
    far = fp.weight == 0
    assert far.sum() > 50 and fp.path_loss is not None and fp.path_loss.fitted.all()
    truth = _field(xy, src, np.array([70.0, 65.0]), np.array([-25.0, -30.0]))
    err_pl = np.abs(fp.mu[far] - truth[far]).mean()
    err_mean = np.abs(plain.mu[far] - truth[far]).mean()
    assert err_pl < 0.3 * err_mean
    assert np.allclose(fp.mu[far], fp.prior_at()[far], atol=1e-4)
    # near the survey the kernel means keep the say: the local means are the same
    near = fp.weight > 1.0
    assert np.allclose(fp.local_means()[near], plain.local_means()[near], atol=1e-3)


@pytest.mark.parametrize("compact", [False, True])
def test_the_wire_forms_carry_the_prior(compact):
    xy = _grid(30, 7)
    placed = _survey(xy, np.array([[8.0, 6.0], [20.0, 2.0]]), 30.0)
    fp = fit_cell_fingerprints(_cells(xy), placed, bandwidth=1.5, prior_weight=0.5,
                               prior="path_loss", version=4)  # fmt: skip
    back = CellFingerprints.from_wire(fp.to_wire(compact=compact))
    assert back.path_loss is not None
    assert np.array_equal(back.path_loss.source, fp.path_loss.source)
    assert np.array_equal(back.path_loss.intercept, fp.path_loss.intercept)
    assert np.allclose(back.mu, fp.mu, atol=0.051)
    if compact:  # the far cells are rebuilt from the prior, not from sent values
        assert np.allclose(back.local_means(), fp.local_means(), atol=0.051)


def test_the_floor_mean_prior_is_unchanged_and_bad_priors_are_refused():
    xy = _grid(30, 7)
    placed = _survey(xy, np.array([[8.0, 6.0], [20.0, 2.0]]), 30.0)
    fp = fit_cell_fingerprints(_cells(xy), placed, bandwidth=1.5, prior_weight=0.05)
    assert fp.path_loss is None and "path_loss" not in fp.to_wire(compact=True)
    assert fp.prior_at().shape == (1, 2)
    with pytest.raises(ValueError, match="prior one of"):
        fit_cell_fingerprints(_cells(xy), placed, prior="gaussian_process")


def test_a_wire_index_outside_the_aps_is_refused():
    doc = PathLossPrior(np.zeros((2, 2)), np.ones(2), -np.ones(2), np.ones(2, bool)).to_wire()
    with pytest.raises(ValueError, match="outside ap_ids"):
        PathLossPrior.from_wire(doc, 1)
