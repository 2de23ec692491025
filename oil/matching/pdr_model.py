"""Step-displacement transitions between route-network cells (beyond the thesis, §8.2.4).

The thesis's transitions follow one motion segment along an edge- or node-state, with the
walking distance from the duration (Eqs. 8.7-8.9) and the turn angle (Eq. 8.3). With a phone
that counts steps and knows its absolute heading (:mod:`oil.motion.pdr`) over a short time
bin, the whole displacement vector ``d_t`` is observed, and the transition between cells
i -> j becomes the Gaussian displacement compatibility

    log p(j | i, d_t) = -|x_j - x_i - d_t|^2 / (2 sigma_t^2),
    sigma_t = sqrt(sigma_0^2 + (k |d_t|)^2)

(unnormalised: the mass of a move that leaves the network is lost to the dead-end state of
Eqs. 8.4-8.5, as in the thesis). Allowed moves are those within ``hops`` cell adjacencies
along the network and ``max_move`` metres (the continuity assumption of §8.1): a move never
crosses a wall the network goes around. The sparsity pattern is built once; each bin only
recomputes the entries' values (O(nnz), no loop over states).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import sparse

from oil.fingerprint.cells import RouteCells
from oil.matching.decode import Transitions, prepare


@dataclass(frozen=True, slots=True)
class DisplacementParams:
    """Noise of the observed displacement per bin and the reach of one transition.

    Parameters
    ----------
    sigma0 : float
        Spread (m) of a bin's displacement at rest: heading bias, stride error, cell size.
    sigma_per_m : float
        Extra spread per metre of displacement (the ``k`` of the module's formula).
    max_move : float
        Euclidean reach (m) of one transition.
    hops : int, optional
        Network reach in cell adjacencies; None: ``max_move / spacing + 1``.

    Examples
    --------
    >>> p = DisplacementParams(sigma_per_m=0.5)
    >>> p.sigma0, p.max_move, p.hops
    (1.0, 5.0, None)
    """

    sigma0: float = 1.0  # m, per bin (heading bias, stride error, cell size)
    sigma_per_m: float = 0.25  # extra sigma per metre of displacement
    max_move: float = 5.0  # m, Euclidean reach of one transition
    hops: int | None = None  # network reach in cell adjacencies (None: max_move / spacing + 1)

    def __post_init__(self) -> None:
        if self.sigma0 <= 0 or self.sigma_per_m < 0 or self.max_move <= 0:
            raise ValueError("DisplacementParams: sigma0, max_move > 0 and sigma_per_m >= 0")


class CellMotionModel:
    """Per-bin sparse log-transitions between cells from an observed displacement.

    The allowed moves (within ``hops`` adjacencies and ``max_move`` metres) are found once;
    :meth:`transitions` only recomputes their log-probabilities for each displacement.

    Parameters
    ----------
    cells : RouteCells
        The cells of one floor's route network.
    params : DisplacementParams, optional
        Noise and reach (default ``DisplacementParams()``).

    Examples
    --------
    Three cells a metre apart on one corridor; a 1 m step east from cell 0 lands on cell 1:

    >>> from scipy import sparse
    >>> from oil.fingerprint.cells import RouteCells
    >>> adj = sparse.csr_matrix(np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], dtype=bool))
    >>> xy = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    >>> cells = RouteCells("F1", xy, np.zeros(3, int), np.full(3, 0.5), np.full(3, "c"), adj, 1.0)
    >>> model = CellMotionModel(cells, DisplacementParams(max_move=2.0))
    >>> model.nnz  # every pair is within reach
    9
    >>> tr = model.transitions(np.array([1.0, 0.0]))
    >>> from_0 = tr.src == 0
    >>> int(tr.dest[tr.seg[from_0]][tr.log_p[from_0].argmax()])
    1
    """

    def __init__(self, cells: RouteCells, params: DisplacementParams | None = None) -> None:
        self.cells = cells
        self.params = params or DisplacementParams()
        p = self.params
        hops = p.hops if p.hops is not None else int(np.ceil(p.max_move / cells.spacing)) + 1
        step = (cells.adjacency + sparse.identity(cells.n, dtype=bool, format="csr")).astype(
            np.float32
        )
        reach = step
        for _ in range(max(0, hops - 1)):
            reach = (reach @ step).astype(bool).astype(np.float32)
        pairs = reach.tocoo()
        off = cells.xy[pairs.col] - cells.xy[pairs.row]
        keep = np.hypot(off[:, 0], off[:, 1]) <= p.max_move
        rows, cols = pairs.row[keep], pairs.col[keep]
        self.offsets_ = off[keep]
        ids = sparse.csr_matrix(
            (np.arange(1, len(rows) + 1, dtype=np.float64), (rows, cols)), shape=(cells.n, cells.n)
        )
        self.template_ = prepare(ids)
        self.entry_ = self.template_.log_p.astype(np.int64) - 1  # CSC entry -> pair index
        self.offsets_ = self.offsets_[self.entry_]

    @property
    def nnz(self) -> int:
        return self.template_.nnz

    def transitions(self, d: np.ndarray) -> Transitions:
        """The prepared log-transition matrix for an observed displacement ``d`` (2,)."""
        p = self.params
        s2 = p.sigma0**2 + (p.sigma_per_m * float(np.hypot(*d))) ** 2
        r = self.offsets_ - np.asarray(d, float)[None, :]
        log_p = -(r[:, 0] ** 2 + r[:, 1] ** 2) / (2.0 * s2)
        return replace(self.template_, log_p=log_p)
