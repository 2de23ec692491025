"""A floor's WiFi emission parameters, fitted on the held-out half of its survey walks.

The emission of :class:`oil.matching.wifi.CellWiFiModel` has four parameters: the inverse
temperature ``beta``, the outlier floor ``eps`` and the survey-support variance's ``kappa``
and ``alpha``. They are fitted (:meth:`~oil.matching.wifi.CellWiFiModel.fit_beta`) on
scans the fingerprints did not learn from: the fingerprints of the even-numbered walks
score the scans of the odd-numbered ones at their true (waypoint-interpolated) positions.
The mall evaluation (:func:`oil.eval.mall.fit_floor`) and the service's cell builder
(:mod:`server.services.cell_fingerprints`) both call :func:`held_out_half` /
:func:`fit_emission`, so the parameters a device is served are the ones the mall's
figures were measured with. Fewer than two walks (or no held-out scan within the held-out
walks' span) leave the defaults, and :attr:`EmissionParams.fitted` says so.

Optionally the emission weighs each AP by its residual variance (:func:`fit_ap_noise`,
:class:`oil.matching.wifi.APNoise`): the residuals of the kernel mean at the true positions
of the *even* walks' scans against fingerprints of the *odd* walks (:func:`swapped_half`,
so the weights never saw the scans the emission's parameters are then fitted on), each
AP's mean squared residual shrunk towards the pooled one by an m-estimate;
:func:`fit_noise_emission` keeps them only where they score better on the held-out half.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from oil.fingerprint.cells import RouteCells, fit_cell_fingerprints, place_scans, positions_at
from oil.matching.wifi import DEFAULT_BETA, APNoise, CellWiFiModel, ScanBatch

#: The grids of the support variance's ``kappa`` and ``alpha`` (``MallConfig``'s defaults;
#: the kappa grid stops at 0.25: a fit at kappa 1 lost one F3 walk by 80 m, docs/mall.md).
SUPPORT_KAPPAS: tuple[float, ...] = (0.02, 0.05, 0.1, 0.25)
SUPPORT_ALPHAS: tuple[float, ...] = (0.0, 2.0, 5.0, 10.0, 20.0)

#: A survey walk as :func:`oil.fingerprint.cells.place_scans` takes it: its scans
#: ``(bssids, rssi, heard_time)``, waypoint times (W,) and positions (W, 2).
Walk = tuple[Sequence[tuple[Sequence[str], np.ndarray, float]], np.ndarray, np.ndarray]


@dataclass(frozen=True, slots=True)
class EmissionParams:
    """A floor's WiFi emission parameters and how they were obtained.

    Parameters
    ----------
    beta, eps, kappa, alpha : float
        As :class:`oil.matching.wifi.CellWiFiModel` takes them (defaults: its defaults).
    fitted : str, default="default"
        ``"held_out"`` (fitted on the held-out half), or why the defaults are used:
        ``"too_few_walks"``, ``"no_held_out_scans"``, ``"default"`` (not fitted, e.g. a
        document from before the parameters were served).
    walks : int, default=0
        The survey walks the fit saw.
    ap_noise : APNoise, optional
        Per-AP weights of the distance (:func:`fit_noise_emission`; None: none).

    Examples
    --------
    >>> p = EmissionParams.from_wire({"beta": 0.01, "eps": 0.001, "kappa": 0.1,
    ...                               "alpha": 5.0, "fitted": "held_out", "walks": 4})
    >>> p.beta, p.kappa, EmissionParams.from_wire(p.to_wire()) == p
    (0.01, 0.1, True)
    >>> EmissionParams.from_wire(None).fitted  # an older document: the defaults
    'default'
    """

    beta: float = DEFAULT_BETA
    eps: float = 1e-4
    kappa: float = 0.0
    alpha: float = 0.0
    fitted: str = "default"
    walks: int = 0
    ap_noise: APNoise | None = None

    def to_wire(self) -> dict[str, Any]:
        """The JSON object served with the cell fingerprints (``emission``; ``ap_noise``
        only when set)."""
        out = {"beta": self.beta, "eps": self.eps, "kappa": self.kappa, "alpha": self.alpha,
               "fitted": self.fitted, "walks": self.walks}  # fmt: skip
        if self.ap_noise is not None:
            out["ap_noise"] = self.ap_noise.to_wire()
        return out

    @classmethod
    def from_wire(cls, doc: Mapping[str, Any] | None) -> EmissionParams:
        """From :meth:`to_wire`'s object; None (a document without one): the defaults."""
        if not doc:
            return cls()
        noise = doc.get("ap_noise")
        return cls(float(doc["beta"]), float(doc["eps"]), float(doc.get("kappa", 0.0)),
                   float(doc.get("alpha", 0.0)), str(doc.get("fitted", "held_out")),
                   int(doc.get("walks", 0)),
                   APNoise.from_wire(noise) if noise else None)  # fmt: skip

    def model(self, fingerprints: Any) -> CellWiFiModel:
        """The emission over ``fingerprints`` (:class:`~oil.fingerprint.cells.CellFingerprints`)."""
        return CellWiFiModel(fingerprints, self.beta, self.eps, kappa=self.kappa,
                             alpha=self.alpha, noise=self.ap_noise)  # fmt: skip


@dataclass(frozen=True, eq=False)
class HeldOutHalf:
    """The even walks' emission and the odd walks' scans at their true positions.

    Parameters
    ----------
    model : CellWiFiModel
        The emission over the fingerprints of the even-numbered walks (defaults).
    batch : ScanBatch
        The odd-numbered walks' scans within their waypoints' span.
    xy : numpy.ndarray
        (S, 2) where those scans were heard.
    walks : int
        All the walks.

    Examples
    --------
    >>> cells, walks = _example()
    >>> half = held_out_half(cells, walks, bandwidth=1.5, prior_weight=0.05)
    >>> half.fit(kappas=()).kappa  # no support variance
    0.0
    """

    model: CellWiFiModel
    batch: ScanBatch
    xy: np.ndarray
    walks: int

    def fit(
        self,
        kappas: Sequence[float] = SUPPORT_KAPPAS,
        alphas: Sequence[float] = SUPPORT_ALPHAS,
        joint_eps: bool = False,
    ) -> EmissionParams:
        """``beta`` and ``eps`` (and, with ``kappas``, ``kappa`` and ``alpha``; ``eps`` with
        them if ``joint_eps``) by :meth:`~oil.matching.wifi.CellWiFiModel.fit_beta` on the
        held-out scans."""
        beta, eps = self.model.fit_beta(self.batch, self.xy, kappas=kappas, alphas=alphas,
                                        joint_eps=joint_eps)  # fmt: skip
        return EmissionParams(beta, eps, self.model.kappa, self.model.alpha, "held_out",
                              self.walks)  # fmt: skip


def held_out_half(
    cells: RouteCells,
    walks: Sequence[Walk],
    *,
    bandwidth: float,
    prior_weight: float,
    adaptive_k: int | None = None,
    paths: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
    held: Sequence[tuple[Sequence[Any], Sequence[np.ndarray] | None]] | None = None,
    prior: str = "floor_mean",
) -> HeldOutHalf | str:
    """Fingerprints of the even-numbered walks (every AP kept) and the scans of the odd ones
    placed at their true positions; or why not (``"too_few_walks"``, ``"no_held_out_scans"``).

    Parameters
    ----------
    cells : RouteCells
        The floor's cells.
    walks : sequence of (scans, way_t, way_xy)
        The survey walks (:func:`oil.fingerprint.cells.place_scans`' form).
    bandwidth, prior_weight, adaptive_k, prior
        :func:`oil.fingerprint.cells.fit_cell_fingerprints`' settings.
    paths : sequence of (t, xy), optional
        Each walk's timed path (default: the lines between its waypoints).
    held : sequence of (scans, exclude or None), optional
        Per walk, the scans the matcher enters and the readings each leaves out (the mall's
        ``TraceInput.phone_scans``; default: the walk's scans, none left out).

    Returns
    -------
    HeldOutHalf or str

    Examples
    --------
    >>> cells, walks = _example()
    >>> half = held_out_half(cells, walks, bandwidth=1.5, prior_weight=0.05)
    >>> half.xy.shape, half.model.n_cells  # the odd walks' 2 x 10 scans
    ((20, 2), 11)
    """
    if len(walks) < 2:
        return "too_few_walks"
    even = range(0, len(walks), 2)
    a = place_scans([walks[i] for i in even], min_readings=1,
                    paths=[paths[i] for i in even] if paths else None)  # fmt: skip
    b_scans, b_xy, b_ex = [], [], []
    for i in range(1, len(walks), 2):
        sc, ex = held[i] if held is not None else (walks[i][0], None)
        way_t, way_xy = paths[i] if paths else (walks[i][1], walks[i][2])
        t = np.array([s[2] for s in sc], float)
        ok = (t >= walks[i][1][0]) & (t <= walks[i][1][-1])
        b_scans += [(s[0], s[1]) for s, k in zip(sc, ok, strict=True) if k]
        if ex is not None:
            b_ex += [e for e, k in zip(ex, ok, strict=True) if k]
        b_xy.append(positions_at(t[ok], way_t, way_xy))
    if not b_scans or not len(a.xy):
        return "no_held_out_scans"
    fp_a = fit_cell_fingerprints(
        cells, a, bandwidth=bandwidth, prior_weight=prior_weight, adaptive_k=adaptive_k,
        prior=prior,
    )  # fmt: skip
    model = CellWiFiModel(fp_a)
    return HeldOutHalf(model, model.batch(b_scans, exclude=b_ex or None), np.concatenate(b_xy),
                       len(walks))  # fmt: skip


def swapped_half(
    cells: RouteCells,
    walks: Sequence[Walk],
    *,
    bandwidth: float,
    prior_weight: float,
    adaptive_k: int | None = None,
    paths: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
    held: Sequence[tuple[Sequence[Any], Sequence[np.ndarray] | None]] | None = None,
    prior: str = "floor_mean",
) -> HeldOutHalf | str:
    """:func:`held_out_half` with the halves' roles swapped: fingerprints of the odd walks
    (and of the last walk when there is an odd number), the even walks' scans held out.

    Parameters
    ----------
    cells, walks, bandwidth, prior_weight, adaptive_k, paths, held, prior
        As :func:`held_out_half` takes them (in the walks' own order).

    Returns
    -------
    HeldOutHalf or str
        As :func:`held_out_half` returns it.

    Examples
    --------
    >>> cells, walks = _example()
    >>> swapped_half(cells, walks, bandwidth=1.5, prior_weight=0.05).xy.shape
    (20, 2)
    """
    order = np.arange(len(walks))
    pairs = order[: len(walks) // 2 * 2].reshape(-1, 2)
    order[: len(pairs) * 2] = pairs[:, ::-1].ravel()  # 1, 0, 3, 2, ...

    def pick(seq: Sequence[Any] | None) -> list[Any] | None:
        return None if seq is None else [seq[int(i)] for i in order]

    return held_out_half(cells, [walks[int(i)] for i in order], bandwidth=bandwidth,
                         prior_weight=prior_weight, adaptive_k=adaptive_k, paths=pick(paths),
                         held=pick(held), prior=prior)  # fmt: skip


def fit_ap_noise(
    half: HeldOutHalf,
    *,
    prior_count: float = 20.0,
    expected: float = 5.0,
    levels: bool = False,
    split: float = 25.0,
    drop_ratio: float | None = None,
    max_weight: float = 10.0,
) -> APNoise:
    """Per-AP weights ``w_a = s0^2 / s_a^2`` from the residuals of ``half``'s held-out scans
    against its fingerprints' cell at their true positions (the nearest cell).

    A reading counts for its AP where the scan hears it or the true cell expects it
    (``mu > expected``, in ``rssi + 100``); elsewhere both are about 0 and say nothing of
    the AP's noise. ``s_a^2 = (sum_a r^2 + prior_count s0^2) / (n_a + prior_count)``, the
    m-estimate of the AP's mean squared residual towards the pooled ``s0^2``.

    Parameters
    ----------
    half : HeldOutHalf
        Fingerprints and the held-out scans at their true positions (:func:`swapped_half`).
    prior_count : float, default=20.0
        The m-estimate's weight (in readings) of the pooled variance.
    expected : float, default=5.0
        Where a cell's mean exceeds this, a scan not hearing the AP counts as a residual.
    levels : bool, default=False
        Also a factor per reading level (not heard, heard up to ``split``, above), the
        pooled variance over that level's, the per-AP variances then of the residuals
        scaled by their level's factor.
    split : float, default=25.0
        The weak / strong boundary (``rssi + 100``).
    drop_ratio : float, optional
        Leave out (weight 0) an AP whose shrunk residual variance is at least this times
        its shrunk variance about the floor's mean scan (no spatial information).
    max_weight : float, default=10.0
        The weights' upper bound.

    Returns
    -------
    APNoise

    Examples
    --------
    AP ``b`` of the example corridor read with 8 dB of noise per scan: it weighs less than
    ``a``.

    >>> cells, walks = _example(noisy_b=8.0)
    >>> half = swapped_half(cells, walks, bandwidth=1.5, prior_weight=0.05)
    >>> w = fit_ap_noise(half).weight
    >>> bool(w[0] > 1 > w[1])
    True
    """
    fp = half.model.fingerprints
    x = half.batch.x.toarray().astype(np.float64)
    cell = cKDTree(fp.xy).query(half.xy)[1]
    mu = np.asarray(fp.mu, np.float64)[cell]
    use = (x > 0) | (mu > expected)
    if half.batch.masked is not None:
        use &= half.batch.masked.toarray() == 0
    r2 = np.where(use, (x - mu) ** 2, 0.0)
    s0 = float(r2.sum() / max(use.sum(), 1))
    level = (1.0, 1.0, 1.0)
    if levels:
        lv = np.where(x <= 0, 0, np.where(x > split, 2, 1))
        v = [float(r2[use & (lv == k)].mean()) if np.any(use & (lv == k)) else s0 for k in range(3)]
        level = tuple(s0 / max(vk, 1e-9) for vk in v)  # type: ignore[assignment]
        r2 = r2 * np.asarray(level)[lv]
    n = use.sum(axis=0)
    var = (r2.sum(axis=0) + prior_count * s0) / (n + prior_count)
    w = np.minimum(s0 / np.maximum(var, 1e-9), max_weight)
    if drop_ratio is not None:
        prior = fp.prior if fp.prior is not None else x.mean(axis=0)
        t2 = np.where(use, (x - np.asarray(prior, float)[None, :]) ** 2, 0.0).sum(axis=0)
        total = (t2 + prior_count * s0) / (n + prior_count)
        w = np.where(var >= drop_ratio * total, 0.0, w)
    return APNoise(tuple(fp.ap_ids), w, (level[0], level[1], level[2]), split)


def fit_noise_emission(
    half: HeldOutHalf,
    noise: APNoise,
    powers: Sequence[float] = (0.5, 1.0),
    kappas: Sequence[float] = SUPPORT_KAPPAS,
    alphas: Sequence[float] = SUPPORT_ALPHAS,
    joint_eps: bool = False,
    fixed_support: bool = False,
) -> EmissionParams:
    """The emission fitted on ``half`` (:meth:`HeldOutHalf.fit`) and, for each of
    ``powers``, with the weights ``noise`` to that power (beta, eps, kappa, alpha refitted
    with them); the weighted fit that scores best on the held-out half
    (:meth:`~oil.matching.wifi.CellWiFiModel.mass_score`) if it beats the plain one, else
    the plain one (``ap_noise`` None). ``half.model`` keeps the plain fit's parameters.

    Parameters
    ----------
    half : HeldOutHalf
        The fingerprints and held-out scans the parameters are fitted on.
    noise : APNoise
        The weights (:func:`fit_ap_noise`, from the other half: :func:`swapped_half`).
    powers : sequence of float, default=(0.5, 1.0)
        The powers of the weights tried.
    kappas, alphas : sequence of float
        The support variance's grids (as :meth:`HeldOutHalf.fit` takes them).
    joint_eps : bool, default=False
        ``eps`` searched with the support variance.
    fixed_support : bool, default=False
        With the weights, ``kappa`` and ``alpha`` stay the plain fit's (only ``beta`` and
        ``eps`` refitted; the weighted emission without the support variance is still a
        candidate of :meth:`~oil.matching.wifi.CellWiFiModel.fit_beta`).

    Returns
    -------
    EmissionParams
        The best fit, its ``ap_noise`` the weights at the chosen power (None: plain).

    Examples
    --------
    >>> cells, walks = _example(noisy_b=8.0)
    >>> half = held_out_half(cells, walks, bandwidth=1.5, prior_weight=0.05)
    >>> noise = fit_ap_noise(swapped_half(cells, walks, bandwidth=1.5, prior_weight=0.05))
    >>> fit_noise_emission(half, noise).ap_noise is not None
    True
    """
    plain = half.fit(kappas, alphas, joint_eps=joint_eps)
    best, score = plain, half.model.mass_score(half.batch, half.xy)
    if fixed_support:
        kappas, alphas = ((plain.kappa,), (plain.alpha,)) if plain.kappa > 0 else ((), (0.0,))
    for p in powers:
        m = CellWiFiModel(half.model.fingerprints, noise=noise.power(float(p)))
        beta, eps = m.fit_beta(half.batch, half.xy, kappas=kappas, alphas=alphas,
                               joint_eps=joint_eps)  # fmt: skip
        sc = m.mass_score(half.batch, half.xy)
        if sc > score:
            best, score = EmissionParams(beta, eps, m.kappa, m.alpha, "held_out", half.walks,
                                         m.noise), sc  # fmt: skip
    return best


def fit_emission(
    cells: RouteCells,
    walks: Sequence[Walk],
    *,
    bandwidth: float,
    prior_weight: float,
    adaptive_k: int | None = None,
    kappas: Sequence[float] = SUPPORT_KAPPAS,
    alphas: Sequence[float] = SUPPORT_ALPHAS,
    prior: str = "floor_mean",
) -> EmissionParams:
    """A floor's emission parameters from its survey walks (:func:`held_out_half`, then
    :meth:`HeldOutHalf.fit`); the defaults, saying why, when they cannot be fitted.

    Parameters
    ----------
    cells : RouteCells
        The floor's cells.
    walks : sequence of (scans, way_t, way_xy)
        The survey walks.
    bandwidth, prior_weight, adaptive_k, prior
        The fingerprints' settings (as the floor's served fingerprints are fitted).
    kappas, alphas : sequence of float
        The support variance's grids (``kappas=()``: no support variance).

    Returns
    -------
    EmissionParams

    Examples
    --------
    Four walks along a 10 m corridor (AP ``a`` fades, ``b`` grows); one walk is too few:

    >>> cells, walks = _example()
    >>> p = fit_emission(cells, walks, bandwidth=1.5, prior_weight=0.05)
    >>> p.fitted, p.walks, p.beta > 0
    ('held_out', 4, True)
    >>> fit_emission(cells, walks[:1], bandwidth=1.5, prior_weight=0.05).fitted
    'too_few_walks'
    """
    half = held_out_half(
        cells, walks, bandwidth=bandwidth, prior_weight=prior_weight, adaptive_k=adaptive_k,
        prior=prior,
    )  # fmt: skip
    if isinstance(half, str):
        return EmissionParams(fitted=half, walks=len(walks))
    return half.fit(kappas, alphas)


def _example(noisy_b: float = 0.0) -> tuple[RouteCells, list[Walk]]:
    """The docstring examples' floor: 11 cells along a 10 m corridor and four walks along
    it at 1 m/s (a scan a second; AP ``a`` fades, AP ``b`` grows, with a walk's offset;
    ``noisy_b``: ``b`` with that much Gaussian noise per scan, seeded)."""
    from scipy import sparse

    xy = np.c_[np.arange(11.0), np.zeros(11)]
    i = np.r_[0:10, 1:11]  # each cell linked to its neighbours
    adj = sparse.csr_matrix((np.ones(20, bool), (i, np.r_[1:11, 0:10])), shape=(11, 11))
    cells = RouteCells("F1", xy, np.zeros(11, int), xy[:, 0] / 10, np.full(11, "c"), adj, 1.0)
    way_t, way_xy = np.array([0.0, 10.0]), np.array([[0.0, 0.0], [10.0, 0.0]])
    noise = np.random.default_rng(0).normal(0.0, 1.0, (4, 10)) * noisy_b
    walks: list[Walk] = [
        ([(("a", "b"), np.array([-30 - 5 * x + k, -80 + 5 * x - k + noise[k, j]]), float(x))
          for j, x in enumerate(np.arange(0.5, 10.0))], way_t, way_xy)
        for k in range(4)
    ]  # fmt: skip
    return cells, walks
