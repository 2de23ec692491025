"""Step-displacement transitions between cells."""

from __future__ import annotations

import numpy as np
import pytest

from oil.fingerprint.cells import route_cells
from oil.matching.decode import viterbi
from oil.matching.pdr_model import CellMotionModel, DisplacementParams
from tests.oil.fingerprint.test_cells import l_network


def test_reach_is_along_the_network():
    cells = route_cells(l_network(), "F1", spacing=1.0)  # 20 cells
    m = CellMotionModel(cells, DisplacementParams(max_move=3.0))
    tr = m.transitions(np.zeros(2))
    dense = np.full((cells.n, cells.n), -np.inf)
    dense[tr.src, np.repeat(np.arange(cells.n), np.diff(tr.indptr))] = tr.log_p
    # cell 0 (0.5, 0) reaches cells within 3 m: 0..3; never the far leg
    assert np.isfinite(dense[0, :4]).all() and not np.isfinite(dense[0, 4:]).any()
    assert dense[0, 0] == pytest.approx(0.0)


def test_displacement_moves_the_peak():
    cells = route_cells(l_network(), "F1", spacing=1.0)
    p = DisplacementParams(sigma0=0.5, sigma_per_m=0.0, max_move=4.0)
    m = CellMotionModel(cells, p)
    tr = m.transitions(np.array([2.0, 0.0]))
    # from cell 3 (3.5, 0): 2 m east is cell 5, log p = 0; cell 4 is 1 m off: -1/(2*0.25)
    col = np.repeat(np.arange(cells.n), np.diff(tr.indptr))
    from3 = tr.src == 3
    got = dict(zip(col[from3].tolist(), tr.log_p[from3].tolist(), strict=True))
    assert got[5] == pytest.approx(0.0)
    assert got[4] == pytest.approx(-2.0)
    # a walk east then north, decoded from displacements alone plus a start at cell 0:
    # the corner is cut at cell 9 (9.5, 0) -> 11 (10, 1.5), cheaper than 8 -> 10
    disp = [np.array([2.0, 0.0])] * 4 + [np.array([0.0, 2.0])] * 4
    log_prior = np.full(cells.n, -np.inf)
    log_prior[0] = 0.0
    res = viterbi(log_prior, [m.transitions(d) for d in disp], np.zeros((9, cells.n)))
    assert res.states.tolist() == [0, 2, 4, 6, 9, 11, 13, 15, 17]


def test_params_validated():
    with pytest.raises(ValueError):
        DisplacementParams(sigma0=0.0)
