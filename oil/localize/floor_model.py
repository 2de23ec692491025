"""A discriminative floor classifier: multinomial logistic regression per building.

Beyond the thesis (issue 16). The naive-Bayes floor mass and the scan k-NN vote of
:class:`~oil.localize.hybrid.HybridLocalizer` are both *generative / instance* estimates;
the competitors of IPIN 2015 with 96 %+ floor hits on UJIIndoorLoc used discriminative
models, which learn which APs *separate* the floors (an AP heard through a stairwell on
two floors gets a small weight, one that stops at a slab a large one) rather than how every
AP sounds on every floor.

Per building, on that building's reference scans, the logit of floor ``f`` for a scan is

``z_f = b_f + sum over heard APs j of (P[j, f] h_j + S[j, f] s_j)``,

with ``h_j = 1 / sqrt(m)`` (m APs heard) and ``s_j = u_j^power / |u^power|``, ``u_j =
max(rssi_j + 105, 0) / 105`` (the positive representation scaled to [0, 1]; power 3): both
unit-norm, so a phone's gain and how many APs it hears matter little, and the strong, near
APs dominate the strength part. ``P`` / ``S`` are the presence / strength weights and
``p = softmax(z)`` over the building's floors. (Measured on UJIIndoorLoc, the floor alone
with the building known: raw ``u`` and ``1`` features 82-85 %, unit-norm power 1 91.4 %,
power 2 / 3 / 4 93.1-93.3 % on the user split, seed 0.) Fitted by L-BFGS
(``scipy.optimize.minimize``) on the mean cross-entropy plus ``l2 * (|P|^2 + |S|^2)``
(biases unpenalised). A scan costs one gather of its heard APs'
rows and a softmax: a few microseconds.

**Where its floor moves the position** (:func:`weak_scan_position`): the hybrid
localizer's position is conditioned on the chosen floor. Where the scan is *unknown* (its
best space's evidence below the localizer's threshold: it matches no fingerprinted space
well, typically a place without reference scans near it), a floor the classifier corrects
holds no fingerprint near the truth either, and conditioning on it moves the position
arbitrarily (UJIIndoorLoc phone split seed 3: the 110 scans it moved to their true floor
had their nearest training scan on that floor at a median 47 m from the truth, and lost
6.9 m each on average). For those scans the position (and its spread) is the one the
localizer gives without the classifier, whose floor is where the scan's signals match
best; their floor and spaces stay the classifier's. Known scans keep the position on the
classifier's floor, which helps there (docs/localization.md).
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np
from scipy import optimize, sparse

if TYPE_CHECKING:
    from oil.localize.naive_bayes import Localization

_MAX, _SUM = np.maximum.reduce, np.add.reduce  # (no Python wrapper)

#: The positive representation's shift (as :data:`oil.localize.hybrid.POSITIVE_SHIFT`).
POSITIVE_SHIFT = 105.0
#: L2 weight of the floor classifier (chosen on the UJI proxy splits, docs/localization.md).
DEFAULT_FLOOR_L2 = 1e-4
#: Weight of the classifier in the hybrid localizer's floor mass (chosen on the UJI proxy
#: splits with :func:`weak_scan_position`, docs/localization.md).
DEFAULT_FLOOR_MODEL_WEIGHT = 0.2


def weak_scan_position(with_model: Localization, without: Localization) -> Localization:
    """``with_model`` (the result with the floor classifier) with the position of
    ``without`` (the same scan's result without it) where the scan is unknown.

    Beyond the thesis (issue 16; the module doc). The position, its ``spread`` and the
    two halves' ``disagreement`` are taken from ``without``; floor, spaces, posterior and
    evidence stay ``with_model``'s. A known scan's result is returned as it is.

    Parameters
    ----------
    with_model, without : Localization
        One scan's results with and without the floor classifier.

    Returns
    -------
    Localization
        ``with_model``, with ``without``'s position if ``with_model.unknown``.

    Examples
    --------
    >>> from oil.localize.naive_bayes import Localization
    >>> def loc(floor, xy, unknown):
    ...     return Localization(("a",), np.ones(1), "a", (("a", 1.0),), xy, unknown, None,
    ...                         0.1, 3, building="0", floor=floor, spread=2.0)
    >>> weak_scan_position(loc("1", (0.0, 0.0), True), loc("2", (5.0, 1.0), True)).position
    (5.0, 1.0)
    >>> r = weak_scan_position(loc("1", (0.0, 0.0), True), loc("2", (5.0, 1.0), True))
    >>> r.floor
    '1'
    >>> weak_scan_position(loc("1", (0.0, 0.0), False), loc("2", (5.0, 1.0), False)).position
    (0.0, 0.0)
    """
    if not with_model.unknown:
        return with_model
    return dataclasses.replace(
        with_model,
        position=without.position,
        spread=without.spread,
        disagreement=without.disagreement,
    )


def _scale(s: np.ndarray, heard: np.ndarray, power: float) -> tuple[np.ndarray, np.ndarray]:
    """Presence ``heard / sqrt(#heard)`` and strength ``s ** power / |s ** power|`` of rows
    (``s`` in [0, 1], ``heard`` 0/1): both unit-norm, so a phone's gain and the number of
    APs it hears do not move the logits; the power weighs the strong (near) APs more."""
    s = s**power
    n = np.sqrt((s * s).sum(axis=-1, keepdims=True))
    c = np.sqrt(heard.sum(axis=-1, keepdims=True))
    return heard / np.maximum(c, 1e-12), s / np.maximum(n, 1e-12)


def _features(x: np.ndarray, shift: float, power: float) -> sparse.csr_matrix:
    """Sparse ``[presence | strength]`` features of dBm rows ``x`` (NaN = not heard)."""
    heard = ~np.isnan(x)
    s = np.where(heard, np.clip((x + shift) / shift, 0.0, None), 0.0)
    h, s = _scale(s, heard.astype(float), power)
    return sparse.hstack([sparse.csr_matrix(h), sparse.csr_matrix(s)], format="csr")


class FloorClassifier:
    """Multinomial logistic regression of the floor, one model per building.

    Parameters
    ----------
    l2 : float, default=DEFAULT_FLOOR_L2
        Weight of the squared-norm penalty on the AP weights.
    shift : float, default=POSITIVE_SHIFT
        ``rssi + shift`` is the strength feature (divided by ``shift``).
    max_iter : int, default=300
        L-BFGS iterations per building.
    power : float, default=3.0
        Exponent of the strength feature (see the module doc).

    Examples
    --------
    Two floors of one building; AP 0 is heard on floor 0, AP 1 on floor 1:

    >>> x = np.array([[-50.0, np.nan], [-55.0, -90.0], [np.nan, -48.0], [-92.0, -52.0]])
    >>> fc = FloorClassifier(l2=1e-2).fit(x, floors=[0, 0, 1, 1], buildings=[0, 0, 0, 0])
    >>> p = fc.proba_indexed(np.array([0, 1]), np.array([-91.0, -50.0]))
    >>> bool(p[1] > 0.8), p.shape
    (True, (2,))
    """

    def __init__(
        self,
        *,
        l2: float = DEFAULT_FLOOR_L2,
        shift: float = POSITIVE_SHIFT,
        max_iter: int = 300,
        power: float = 3.0,
    ) -> None:
        self.power = power
        self.l2 = l2
        self.shift = shift
        self.max_iter = max_iter

    def fit(
        self,
        x: np.ndarray,
        floors: np.ndarray | list[int],
        buildings: np.ndarray | list[int],
        *,
        n_floors: int = 0,
    ) -> FloorClassifier:
        """Fit on dBm rows ``x`` (n, n_aps; NaN = not heard) with floor codes ``floors`` and
        the building code of each floor's scans ``buildings`` (n,); at least ``n_floors``
        floor codes (a floor with no scans gets probability 0).

        Parameters
        ----------
        x : ndarray, shape (n, n_aps)
            Reference scans over the localizer's AP columns.
        floors, buildings : array of int, shape (n,)
            Each scan's (global) floor code and its building's code.
        n_floors : int, default=0
            The number of floor codes (at least ``max(floors) + 1``).

        Returns
        -------
        FloorClassifier
            ``self``, with ``weights_`` (2 n_aps, n_floors), ``bias_`` and
            ``floor_building_`` (-1 for a floor without scans).
        """
        x = np.asarray(x, dtype=float)
        floors = np.asarray(floors, dtype=np.int64)
        buildings = np.asarray(buildings, dtype=np.int64)
        n_aps = x.shape[1]
        nf = max(int(floors.max()) + 1 if floors.size else 0, int(n_floors))
        self.n_aps_ = n_aps
        self.weights_ = np.zeros((2 * n_aps, nf))
        self.bias_ = np.full(nf, -np.inf)
        self.floor_building_ = np.full(nf, -1, dtype=np.int64)
        for b in np.unique(buildings):
            rows = np.flatnonzero(buildings == b)
            fb = np.unique(floors[rows])
            self.floor_building_[fb] = b
            if fb.size == 1:  # one floor: certain
                self.bias_[fb] = 0.0
                continue
            w, bias = self._fit_building(
                _features(x[rows], self.shift, self.power), floors[rows], fb
            )
            self.weights_[:, fb] = w
            self.bias_[fb] = bias
        # the softmax per building as segment reductions over the floors sorted by building
        valid = np.flatnonzero(self.floor_building_ >= 0)
        self.order_ = valid[np.argsort(self.floor_building_[valid], kind="stable")]
        sizes = np.unique(self.floor_building_[self.order_], return_counts=True)[1]
        self.sizes_ = sizes
        self.starts_ = (np.cumsum(sizes) - sizes).astype(np.intp)
        self._compile()
        return self

    def _compile(self) -> None:
        """What :meth:`proba_indexed` reads per scan: the weights' and biases' columns in
        building order, and whether that order is every floor in code order within one
        building of fewer than 8 floors (then the softmax is one max, one sum and no
        scatter; ``np.add.reduce`` sums fewer than 8 values in order, as ``reduceat``)."""
        self.w_ordered_ = np.ascontiguousarray(self.weights_[:, self.order_])
        # (presence | strength, AP, floor): one take of a scan's APs gives its rows of both
        self.w_split_ = self.w_ordered_.reshape(2, -1, self.order_.size)
        self.bias_ordered_ = self.bias_[self.order_]
        nf = self.bias_.size
        self.one_building_ = bool(
            self.sizes_.size == 1 and nf < 8 and np.array_equal(self.order_, np.arange(nf))
        )

    def _fit_building(
        self, feats: sparse.csr_matrix, floors: np.ndarray, fb: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """L-BFGS on one building's scans: the weights (d, k) and biases (k,) of floors ``fb``."""
        n, d = feats.shape
        k = fb.size
        y = np.searchsorted(fb, floors)
        onehot = np.zeros((n, k))
        onehot[np.arange(n), y] = 1.0
        used = np.asarray(feats.getnnz(axis=0) > 0)  # columns heard in this building
        a = feats[:, used].tocsr()
        at = a.T.tocsr()
        m = int(used.sum())

        def loss(theta: np.ndarray) -> tuple[float, np.ndarray]:
            w = theta[: m * k].reshape(m, k)
            bias = theta[m * k :]
            z = a @ w + bias
            z -= z.max(axis=1, keepdims=True)
            lse = np.log(np.exp(z).sum(axis=1))
            nll = float((lse - z[np.arange(n), y]).sum()) / n
            g = (np.exp(z - lse[:, None]) - onehot) / n
            grad_w = at @ g + 2 * self.l2 * w
            return nll + self.l2 * float((w * w).sum()), np.r_[grad_w.ravel(), g.sum(axis=0)]

        res = optimize.minimize(
            loss,
            np.zeros(m * k + k),
            jac=True,
            method="L-BFGS-B",
            options={"maxiter": self.max_iter},
        )
        self.converged_ = getattr(self, "converged_", True) and bool(res.success)
        self.n_iter_ = max(getattr(self, "n_iter_", 0), int(res.nit))
        w = np.zeros((d, k))
        w[used] = res.x[: m * k].reshape(m, k)
        return w, res.x[m * k :]

    def proba_indexed(self, cols: np.ndarray, rssi: np.ndarray) -> np.ndarray:
        """Floor probabilities of one scan (AP columns ``cols``, readings ``rssi`` in dBm):
        the softmax within each building, the sum per building 1 (building from the caller).

        Parameters
        ----------
        cols : array of int
            The heard APs' columns (the fit's AP columns).
        rssi : ndarray
            Their readings (dBm, no NaN).

        Returns
        -------
        ndarray, shape (n_floors,)
            ``p[f]``: the probability of floor ``f`` given its building; 0 for a floor
            without scans.
        """
        z = self._logits(cols, rssi)
        if self.one_building_:  # every floor, in code order, one building
            return np.array(self._softmax(z.tolist()))
        z -= np.repeat(np.maximum.reduceat(z, self.starts_), self.sizes_)
        e = np.exp(z)
        p = np.zeros(self.bias_.size)
        p[self.order_] = e / np.repeat(np.add.reduceat(e, self.starts_), self.sizes_)
        return p

    def proba_list(self, cols: np.ndarray, rssi: np.ndarray) -> list[float]:
        """:meth:`proba_indexed` as a list, for a classifier of one building (``one_building_``:
        its few floors' softmax in plain floats)."""
        assert self.one_building_
        return self._softmax(self._logits(cols, rssi).tolist())

    @staticmethod
    def _softmax(z: list[float]) -> list[float]:
        """The softmax of a few logits (the sum in order, as ``np.add.reduce`` below 8)."""
        top = max(z)
        e = [math.exp(x - top) for x in z]
        total = 0.0
        for x in e:
            total += x
        return [x / total for x in e]

    def _logits(self, cols: np.ndarray, rssi: np.ndarray) -> np.ndarray:
        """The floors' logits in building order (``order_``) of one scan."""
        cols = np.asarray(cols, dtype=np.intp)
        if not hasattr(self, "w_split_"):  # (fitted before _compile made it)
            self._compile()
        m = cols.size
        u = (np.asarray(rssi, dtype=float) + self.shift) / self.shift
        np.maximum(u, 0.0, out=u)
        u **= self.power
        norm = math.sqrt(float(u @ u))
        # presence weights 1 / sqrt(m) and unit-norm strengths (as _scale): one gather, one
        # product, then the softmax per building as segment reductions (no loop)
        v = np.empty(2 * m)
        v[:m] = 1.0 / math.sqrt(max(m, 1))  # (sqrt is correctly rounded: the same float)
        v[m:] = u / norm if norm > 0 else u
        # the presence rows of cols, then their strength rows (as in ``v``)
        z = v @ self.w_split_.take(cols, axis=1).reshape(2 * m, self.w_split_.shape[2])
        z += self.bias_ordered_
        return z
