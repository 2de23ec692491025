"""A calibrated uncertainty radius for a localization (beyond the thesis).

The posterior of naive Bayes is over-confident and its spread says little about the error on
its own: the large errors are mostly a confident, wrong space. The radius at level ``q`` is a
linear *quantile regression* of ``log(1 + error)`` on a few per-scan signals that every
result carries:

* ``spread``: posterior-weighted RMS distance of the top spaces from the position
  (``log(1 + spread)``);
* ``floor_doubt``: ``1 - floor_probability`` (the mass outside the chosen floor);
* ``evidence``: the best space's strength log-likelihood ratio per heard AP, clipped to
  [-3, 3] (low for an unfamiliar phone or a place without fingerprints);

and, where reference scans are kept (:class:`~oil.localize.hybrid.HybridLocalizer`):

* ``disagreement``: distance between the two position estimates that are blended, the
  naive-Bayes centroid and the k-NN position (``log(1 + d)``);
* ``similarity``: cosine similarity to the most similar reference scan.

``radius = expm1(x . b_q)``, with ``b_q`` minimising the pinball loss at ``q``
(:func:`fit_radius_model`, a linear programme). The coefficients are fitted on *training
data only*, on out-of-fold localizations (phones held out in turn:
:func:`oil.eval.uji_radius.fit_radius_cv`), so the radius carries the error of unseen phones.
:data:`DEFAULT_RADIUS_MODELS` are those coefficients fitted on the whole UJIIndoorLoc
training file; their coverage per proxy split is in docs/localization.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np


class Localization(Protocol):
    """What a radius needs of a result (:class:`oil.localize.naive_bayes.Localization` has it).

    Examples
    --------
    >>> from oil.localize.naive_bayes import Localization as Result
    >>> r: Localization = Result((), np.zeros(0), None, (), None, True, "x", 0.0, 0)
    >>> r.spread is None and r.similarity is None
    True
    """

    @property
    def position(self) -> tuple[float, float] | None: ...
    @property
    def evidence(self) -> float: ...
    @property
    def floor_probability(self) -> float | None: ...
    @property
    def spread(self) -> float | None: ...
    @property
    def disagreement(self) -> float | None: ...
    @property
    def similarity(self) -> float | None: ...


#: The signals of a fingerprints-only result (no reference scans).
FINGERPRINT_FEATURES: tuple[str, ...] = ("spread", "floor_doubt", "evidence")
#: The signals of a result that blended a k-NN over reference scans.
HYBRID_FEATURES: tuple[str, ...] = (
    "spread",
    "floor_doubt",
    "evidence",
    "disagreement",
    "similarity",
)
#: Levels the default models are fitted for.
LEVELS: tuple[float, ...] = (0.68, 0.95)


def feature_value(res: Localization, name: str) -> float:
    """One transformed signal of ``res`` (see the module doc); missing values are neutral.

    The transforms (``log1p`` of distances, clipping of the evidence and the similarity)
    keep each signal's range bounded, so that a linear model in them stays sane on outliers.

    Parameters
    ----------
    res : Localization
        A localization result.
    name : str
        One of ``spread``, ``floor_doubt``, ``evidence``, ``disagreement``, ``similarity``.

    Returns
    -------
    float
        The signal (a missing one as if it were uninformative: no spread, no floor doubt,
        full similarity; a non-finite evidence as -3).

    Raises
    ------
    ValueError
        For an unknown name.

    Examples
    --------
    >>> from oil.localize.naive_bayes import Localization
    >>> r = Localization((), np.zeros(0), None, (), (0.0, 0.0), False, None, 9.0, 3,
    ...                  floor_probability=0.75, spread=math.e - 1)
    >>> feature_value(r, "spread"), feature_value(r, "floor_doubt"), feature_value(r, "evidence")
    (1.0, 0.25, 3.0)
    """
    if name == "spread":
        return math.log1p(res.spread or 0.0)
    if name == "floor_doubt":
        return 1.0 - (res.floor_probability if res.floor_probability is not None else 1.0)
    if name == "evidence":
        e = res.evidence
        return min(max(e, -3.0), 3.0) if math.isfinite(e) else -3.0
    if name == "disagreement":
        return math.log1p(res.disagreement or 0.0)
    if name == "similarity":
        return min(max(res.similarity if res.similarity is not None else 1.0, 0.0), 1.0)
    raise ValueError(f"unknown radius feature {name!r}")


@dataclass(frozen=True)
class RadiusModel:
    """Quantile-regression radius: ``expm1(b0 + sum_j b_j x_j)`` metres at each level.

    Parameters
    ----------
    features : tuple of str
        Signal names (:func:`feature_value`), in coefficient order after the intercept.
    coef : mapping float -> tuple of float
        Per level (e.g. 0.68), the intercept then one coefficient per feature.

    Examples
    --------
    >>> m = RadiusModel(("spread",), {0.68: (math.log(5.0), 0.0)})  # a constant 4 m
    >>> from oil.localize.naive_bayes import Localization
    >>> r = Localization((), np.zeros(0), None, (), (0.0, 0.0), False, None, 1.0, 3, spread=2.0)
    >>> round(m.radius(r, 0.68), 6)
    4.0
    """

    features: tuple[str, ...]
    coef: Mapping[float, tuple[float, ...]]

    def design(self, res: Localization) -> np.ndarray:
        """``[1, x_1, ..., x_p]`` for ``res``."""
        return np.array([1.0, *(feature_value(res, f) for f in self.features)])

    def radius(self, res: Localization, level: float = 0.68) -> float:
        """The radius (m) at ``level``; ``KeyError`` for a level the model was not fitted
        for."""
        b = self.coef[level]
        z = float(self.design(res) @ np.asarray(b))
        return max(math.expm1(min(z, 20.0)), 0.0)

    def to_dict(self) -> dict[str, object]:
        """JSON-able form (``from_dict`` inverts it)."""
        return {
            "features": list(self.features),
            "coef": {str(k): list(v) for k, v in self.coef.items()},
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, object]) -> RadiusModel:
        """Inverse of :meth:`to_dict`."""
        coef = doc["coef"]
        assert isinstance(coef, Mapping)
        feats = doc["features"]
        assert isinstance(feats, Sequence)
        return cls(tuple(str(f) for f in feats), {float(k): tuple(v) for k, v in coef.items()})


def design_matrix(results: Sequence[Localization], features: Sequence[str]) -> np.ndarray:
    """Rows ``[1, x_1, ..., x_p]`` of ``results``.

    Parameters
    ----------
    results : sequence of Localization
        The localizations, one row each.
    features : sequence of str
        Signal names (:func:`feature_value`).

    Returns
    -------
    ndarray, shape (len(results), len(features) + 1)
        The intercept column of ones, then one column per feature (empty rows for no
        results).

    Examples
    --------
    >>> from oil.localize.naive_bayes import Localization
    >>> r = Localization((), np.zeros(0), None, (), (0.0, 0.0), False, None, 1.0, 3, spread=0.0)
    >>> design_matrix([r, r], ("spread", "evidence")).tolist()
    [[1.0, 0.0, 1.0], [1.0, 0.0, 1.0]]
    """
    return np.array([[1.0, *(feature_value(r, f) for f in features)] for r in results]).reshape(
        len(results), len(features) + 1
    )


def quantile_regression(x: np.ndarray, y: np.ndarray, level: float) -> np.ndarray:
    """Linear quantile regression: ``b`` minimising ``sum rho_level(y - x b)`` (the pinball
    loss), as a linear programme (HiGHS).

    The pinball loss makes ``x b`` the ``level`` quantile of ``y`` given ``x``, so a fitted
    radius covers that share of the errors without assuming their distribution.

    Parameters
    ----------
    x : ndarray, shape (n, p)
        The design matrix (:func:`design_matrix`).
    y : ndarray, shape (n,)
        The responses (``log1p`` of the errors).
    level : float
        The quantile, in (0, 1).

    Returns
    -------
    ndarray, shape (p,)
        The coefficients.

    Raises
    ------
    RuntimeError
        If the linear programme fails.

    Examples
    --------
    >>> x = np.ones((5, 1))
    >>> quantile_regression(x, np.array([1.0, 2.0, 3.0, 4.0, 5.0]), 0.5).round(6).tolist()
    [3.0]
    """
    from scipy.optimize import linprog
    from scipy.sparse import coo_array

    n, p = x.shape
    c = np.r_[np.zeros(p), np.full(n, level), np.full(n, 1.0 - level)]
    # [x | I | -I] (b, u+, u-) = y, u+, u- >= 0: the residual's positive and negative parts
    rows = np.r_[np.repeat(np.arange(n), p), np.arange(n), np.arange(n)]
    cols = np.r_[np.tile(np.arange(p), n), p + np.arange(n), p + n + np.arange(n)]
    vals = np.r_[x.ravel(), np.ones(n), -np.ones(n)]
    a = coo_array((vals, (rows, cols)), shape=(n, p + 2 * n)).tocsr()
    bounds: list[tuple[float | None, float | None]] = [(None, None)] * p + [(0.0, None)] * (2 * n)
    sol = linprog(c, A_eq=a, b_eq=y, bounds=bounds, method="highs")  # type: ignore[call-overload]
    if not sol.success:
        raise RuntimeError(f"quantile regression failed: {sol.message}")
    return np.asarray(sol.x[:p])


def fit_radius_model(
    results: Sequence[Localization],
    errors: np.ndarray,
    *,
    features: Sequence[str] | None = None,
    levels: Sequence[float] = LEVELS,
) -> RadiusModel:
    """Fit a :class:`RadiusModel` on localizations with known errors (m).

    ``features`` default: :data:`HYBRID_FEATURES` if the results carry a k-NN similarity,
    else :data:`FINGERPRINT_FEATURES`. Results without a position or error are skipped.
    Fit it on out-of-sample results (held-out phones), never on the scans it will be
    measured on.

    Parameters
    ----------
    results : sequence of Localization
        Localizations whose true errors are known.
    errors : ndarray, shape (len(results),)
        Their errors (m); NaN ones are skipped.
    features : sequence of str or None, default=None
        The signals (None: chosen from the results, as above).
    levels : sequence of float, default=LEVELS
        The coverage levels, one quantile regression each.

    Returns
    -------
    RadiusModel
        The fitted coefficients per level.

    Examples
    --------
    >>> from oil.localize.naive_bayes import Localization
    >>> def res(s):
    ...     return Localization((), np.zeros(0), None, (), (0.0, 0.0), False, None, 1.0, 3,
    ...                         spread=s)
    >>> rs = [res(s) for s in (0.0, 10.0) for _ in range(50)]
    >>> errs = np.r_[np.linspace(0.1, 2.0, 50), np.linspace(1.0, 20.0, 50)]
    >>> m = fit_radius_model(rs, errs, levels=(0.5,))
    >>> m.radius(res(0.0), 0.5) < m.radius(res(10.0), 0.5)
    True
    """
    errors = np.asarray(errors, dtype=float)
    ok = np.array([r.position is not None for r in results], dtype=bool) & np.isfinite(errors)
    kept = [r for r, k in zip(results, ok, strict=True) if k]
    if features is None:
        features = (
            HYBRID_FEATURES if kept and kept[0].similarity is not None else FINGERPRINT_FEATURES
        )
    x = design_matrix(kept, features)
    y = np.log1p(errors[ok])
    coef = {float(q): tuple(float(v) for v in quantile_regression(x, y, q)) for q in levels}
    return RadiusModel(tuple(features), coef)


#: Fitted on the UJIIndoorLoc training file (all of it), out-of-fold over four groups of
#: phones (:func:`oil.eval.uji_radius.fit_radius_cv`); see docs/localization.md.
DEFAULT_RADIUS_MODELS: dict[str, RadiusModel] = {
    "hybrid": RadiusModel(
        HYBRID_FEATURES,
        {
            0.68: (2.100, 0.317, 0.671, -0.460, 0.344, -0.529),
            0.95: (4.603, 0.067, 1.438, -0.742, 0.247, -1.231),
        },
    ),
    "fingerprints": RadiusModel(
        FINGERPRINT_FEATURES,
        {
            0.68: (2.111, 0.560, 1.495, -0.744),
            0.95: (3.730, 0.434, 1.778, -1.090),
        },
    ),
}


def default_radius_model(res: Localization) -> RadiusModel:
    """The default model for ``res``: ``hybrid`` if it blended a k-NN, else ``fingerprints``.

    Parameters
    ----------
    res : Localization
        A localization result (a k-NN blend carries a ``similarity``).

    Returns
    -------
    RadiusModel
        One of :data:`DEFAULT_RADIUS_MODELS`.

    Examples
    --------
    >>> from oil.localize.naive_bayes import Localization
    >>> r = Localization((), np.zeros(0), None, (), (0.0, 0.0), False, None, 1.0, 3)
    >>> default_radius_model(r).features == FINGERPRINT_FEATURES
    True
    """
    return DEFAULT_RADIUS_MODELS["hybrid" if res.similarity is not None else "fingerprints"]
