"""Device calibration: pairwise linear transforms of RSSI (thesis §4.4.1, Eq. 4.4).

``S_bar^B_{i,l} = beta_A^B S_bar^A_{i,l} + alpha_A^B`` — the mean RSSI a device B reports for
AP ``i`` at location ``l`` is a linear function of what device A reports. The coefficients
are fitted by linear least squares on co-located (AP, location) means, excluding pairs
differing by more than 20 dB (as in the thesis).

:class:`DeviceCalibration` goes one step further for organic data: it learns one transform
per device model onto a common reference scale from the binds where models overlap (the
same spaces measured by several models), chaining through models that overlap the already
calibrated ones. The client applies it to its scans before localizing.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Pairs whose means differ by more than this (dB) are excluded from the fit (§4.4.1).
MAX_PAIR_DIFFERENCE_DB = 20.0


@dataclass(frozen=True)
class LinearCalibration:
    """``s_target = beta * s_source + alpha`` (Eq. 4.4).

    Parameters
    ----------
    beta : float, default=1.0
        The slope.
    alpha : float, default=0.0
        The offset (dB).
    n_pairs : int, default=0
        Paired means the fit used (0: not fitted).
    residual_db : float, default=nan
        RMS residual of the fit (dB).

    Examples
    --------
    >>> cal = LinearCalibration(beta=1.0, alpha=-3.0)
    >>> cal.apply([-60.0, np.nan]).tolist(), cal.inverse().alpha
    ([-63.0, nan], 3.0)
    """

    beta: float = 1.0
    alpha: float = 0.0
    n_pairs: int = 0
    residual_db: float = float("nan")

    def apply(self, rssi: np.ndarray | float) -> np.ndarray:
        """Transform readings (NaN, i.e. not detected, stays NaN)."""
        return self.beta * np.asarray(rssi, dtype=float) + self.alpha

    def inverse(self) -> LinearCalibration:
        return LinearCalibration(
            1.0 / self.beta, -self.alpha / self.beta, self.n_pairs, self.residual_db
        )


def fit_linear_calibration(
    source_means: np.ndarray,
    target_means: np.ndarray,
    *,
    max_difference: float = MAX_PAIR_DIFFERENCE_DB,
    min_pairs: int = 3,
    slope: bool = True,
) -> LinearCalibration:
    """Least-squares fit of Eq. 4.4 on paired mean RSSI values (NaN pairs are ignored).

    Pairs with ``|source - target| > max_difference`` are excluded. With fewer than
    ``min_pairs`` usable pairs (or no spread in ``source``), or with ``slope=False``, the
    fit is a pure offset (beta = 1); with no pairs at all it is the identity.

    Parameters
    ----------
    source_means : ndarray
        Mean RSSI (dBm) of the source device, one per (location, AP) pair.
    target_means : ndarray
        The target device's means of the same pairs (same shape).
    max_difference : float, default=MAX_PAIR_DIFFERENCE_DB
        Pairs whose means differ by more (dB) are left out (§4.4.1).
    min_pairs : int, default=3
        Fewest usable pairs for a slope.
    slope : bool, default=True
        Fit the slope (False: an offset only).

    Returns
    -------
    LinearCalibration
        The fit, with the pairs used and the RMS residual.

    Examples
    --------
    >>> src = np.array([-80.0, -70.0, -60.0, -50.0])
    >>> cal = fit_linear_calibration(src, 0.9 * src - 8.0)
    >>> round(cal.beta, 6), round(cal.alpha, 6), cal.n_pairs
    (0.9, -8.0, 4)
    >>> fit_linear_calibration(src, src + 4.0, slope=False).alpha
    4.0
    """
    s = np.asarray(source_means, dtype=float).ravel()
    t = np.asarray(target_means, dtype=float).ravel()
    ok = np.isfinite(s) & np.isfinite(t) & (np.abs(s - t) <= max_difference)
    s, t = s[ok], t[ok]
    if s.size == 0:
        return LinearCalibration()
    if not slope or s.size < min_pairs or np.ptp(s) < 1e-9:
        off = float(np.mean(t - s))
        return LinearCalibration(1.0, off, int(s.size), float(np.std(t - s - off)))
    a = np.c_[s, np.ones_like(s)]
    (beta, alpha), *_ = np.linalg.lstsq(a, t, rcond=None)
    res = t - (beta * s + alpha)
    return LinearCalibration(
        float(beta), float(alpha), int(s.size), float(np.sqrt(np.mean(res**2)))
    )


def location_means(
    rssi: np.ndarray, location: np.ndarray, n_locations: int | None = None
) -> np.ndarray:
    """Mean RSSI per (location, AP) over the scans that detected the AP (NaN if none).

    ``rssi`` is (n_scans, n_aps) with NaN = not detected; ``location`` integer codes.

    Parameters
    ----------
    rssi : array (n_scans, n_aps)
        Readings in dBm, NaN where the AP was not detected.
    location : array (n_scans,) of int
        Location code of each scan.
    n_locations : int, optional
        Number of rows (default: the largest code + 1).

    Returns
    -------
    array (n_locations, n_aps)

    Examples
    --------
    >>> rssi = np.array([[-50.0, np.nan], [-60.0, -70.0], [-40.0, np.nan]])
    >>> location_means(rssi, np.array([0, 0, 1])).tolist()
    [[-55.0, -70.0], [-40.0, nan]]
    """
    r = np.asarray(rssi, dtype=float)
    loc = np.asarray(location, dtype=np.int64)
    n_loc = int(loc.max()) + 1 if n_locations is None else n_locations
    heard = ~np.isnan(r)
    sums = np.zeros((n_loc, r.shape[1]))
    cnt = np.zeros((n_loc, r.shape[1]))
    np.add.at(sums, loc, np.where(heard, r, 0.0))
    np.add.at(cnt, loc, heard)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, sums / cnt, np.nan)


def fit_pairwise(
    rssi_a: np.ndarray,
    loc_a: np.ndarray,
    rssi_b: np.ndarray,
    loc_b: np.ndarray,
    *,
    max_difference: float = MAX_PAIR_DIFFERENCE_DB,
) -> LinearCalibration:
    """Eq. 4.4 from device A to device B on co-located scans (same location codes).

    Parameters
    ----------
    rssi_a, loc_a : arrays (n_a, n_aps), (n_a,)
        Device A's scans and their location codes.
    rssi_b, loc_b : arrays (n_b, n_aps), (n_b,)
        Device B's scans over the same APs and codes.
    max_difference : float, default=20.0
        (location, AP) pairs whose means differ by more (dB) are left out of the fit.

    Returns
    -------
    LinearCalibration
        ``beta * s_a + alpha`` approximates device B's reading.

    Examples
    --------
    Device A reads ``0.9 s - 10`` where device B reads ``s``:

    >>> b = np.array([[-50.0, -60.0, -70.0], [-40.0, -55.0, -80.0]])
    >>> cal = fit_pairwise(0.9 * b - 10, np.array([0, 1]), b, np.array([0, 1]))
    >>> round(cal.beta, 3), round(cal.alpha, 3), cal.n_pairs
    (1.111, 11.111, 6)
    """
    n = int(max(np.max(loc_a, initial=-1), np.max(loc_b, initial=-1))) + 1
    return fit_linear_calibration(
        location_means(rssi_a, loc_a, n),
        location_means(rssi_b, loc_b, n),
        max_difference=max_difference,
    )


class DeviceCalibration:
    """Per-device-model calibration onto a common reference scale.

    Parameters
    ----------
    reference : str or None, default=None
        The model whose scale is the reference; ``None`` picks the model with most scans.
    max_difference : float, default=20.0
        Pairs differing by more than this are excluded (§4.4.1).
    min_pairs : int, default=20
        A model is calibrated only against at least this many co-located (space, AP) pairs;
        models without enough overlap keep the identity.
    slope : bool, default=False
        Fit Eq. 4.4's slope too. Off by default: on UJIIndoorLoc, least-squares slopes
        chained through models shrink towards 0 (errors in both variables; beta down to
        0.14 for some phones), while offsets alone are stable and help a little
        (docs/localization.md). ``True`` gives the thesis's full linear transform.

    Examples
    --------
    Phone ``b`` reads 6 dB below phone ``a`` at the same 30 locations:

    >>> rng = np.random.default_rng(0)
    >>> loc = np.repeat(np.arange(30), 4)
    >>> model = np.tile(np.array(["a", "a", "b", "b"]), 30)
    >>> rssi = rng.uniform(-90, -40, (30, 6))[loc] - 6.0 * (model == "b")[:, None]
    >>> cal = DeviceCalibration(reference="a", min_pairs=5).fit(rssi, loc, model)
    >>> fixed = cal.transform(rssi[2:3], "b")
    >>> round(cal.transforms_["b"].alpha, 3), bool(np.allclose(fixed, rssi[0:1]))
    (6.0, True)
    """

    #: Usable (space, AP) pair count per model (set by :func:`fit_to_fingerprints`).
    pairs_: dict[str, int]

    def __init__(
        self,
        *,
        reference: str | None = None,
        max_difference: float = MAX_PAIR_DIFFERENCE_DB,
        min_pairs: int = 20,
        slope: bool = False,
    ) -> None:
        self.reference = reference
        self.max_difference = max_difference
        self.min_pairs = min_pairs
        self.slope = slope

    def fit(self, rssi: np.ndarray, location: np.ndarray, model: np.ndarray) -> DeviceCalibration:
        """Learn transforms from scans ``rssi`` (NaN = not heard) at ``location`` by ``model``."""
        r = np.asarray(rssi, dtype=float)
        loc = np.unique(np.asarray(location), return_inverse=True)[1].ravel()
        models = np.asarray(model).astype(str)
        names, counts = np.unique(models, return_counts=True)
        ref = self.reference if self.reference is not None else str(names[np.argmax(counts)])
        if ref not in names:
            raise ValueError(f"reference model {ref!r} has no scans")
        n_loc = int(loc.max()) + 1
        means = {m: location_means(r[models == m], loc[models == m], n_loc) for m in names}
        self.reference_ = ref
        self.transforms_: dict[str, LinearCalibration] = {ref: LinearCalibration()}
        # Target scale: the mean of the already calibrated models' (transformed) means.
        acc_sum = np.where(np.isnan(means[ref]), 0.0, means[ref])
        acc_n = (~np.isnan(means[ref])).astype(float)
        pending = set(map(str, names)) - {ref}
        while pending:
            target = np.where(acc_n > 0, acc_sum / np.maximum(acc_n, 1), np.nan)
            overlap = {m: int(np.sum(~np.isnan(means[m]) & ~np.isnan(target))) for m in pending}
            m = max(overlap, key=lambda k: (overlap[k], k))
            if overlap[m] < self.min_pairs:
                break
            cal = fit_linear_calibration(
                means[m], target, max_difference=self.max_difference, slope=self.slope
            )
            self.transforms_[m] = cal
            tm = cal.apply(means[m])
            have = ~np.isnan(tm)
            acc_sum = acc_sum + np.where(have, tm, 0.0)
            acc_n = acc_n + have
            pending.discard(m)
        self.uncalibrated_ = sorted(pending)
        return self

    def transform(self, rssi: np.ndarray, model: str) -> np.ndarray:
        """``rssi`` of device ``model`` on the reference scale (identity for unknown models)."""
        if not hasattr(self, "transforms_"):
            raise RuntimeError("DeviceCalibration is not fitted")
        return self.transforms_.get(str(model), LinearCalibration()).apply(rssi)

    def transform_scan(self, scan: Mapping[str, float], model: str) -> dict[str, float]:
        """A scan ``{ap: dBm}`` of device ``model`` on the reference scale."""
        cal = self.transforms_.get(str(model), LinearCalibration())
        return {a: float(cal.beta * v + cal.alpha) for a, v in scan.items()}

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (for the client)."""
        return {
            "reference": self.reference_,
            "slope": self.slope,
            "transforms": {
                m: {"beta": c.beta, "alpha": c.alpha, "n_pairs": c.n_pairs}
                for m, c in self.transforms_.items()
            },
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> DeviceCalibration:
        self = cls(reference=doc["reference"], slope=bool(doc.get("slope", False)))
        self.reference_ = doc["reference"]
        self.transforms_ = {
            m: LinearCalibration(float(v["beta"]), float(v["alpha"]), int(v.get("n_pairs", 0)))
            for m, v in doc["transforms"].items()
        }
        self.uncalibrated_ = []
        return self


def fit_to_fingerprints(
    pool_sum: np.ndarray,
    pool_count: np.ndarray,
    models: Mapping[str, tuple[np.ndarray, np.ndarray]],
    *,
    in_pool: bool = True,
    max_difference: float = MAX_PAIR_DIFFERENCE_DB,
    min_pairs: int = 20,
    slope: bool = False,
) -> DeviceCalibration:
    """Per-model Eq. 4.4 onto the scale the fingerprints are on (their pooled readings).

    The fingerprints mix every model's raw readings, so a scan must be mapped onto that
    mix. Model ``m`` is fitted on the (location, AP) pairs where it has readings and the
    pool has readings of other models (where it is alone the pool is its own scale);
    target: the pooled mean there. Fitting against the pool of the *others* instead would
    swap the scales of two models sharing every space evenly.

    Parameters
    ----------
    pool_sum, pool_count : numpy.ndarray
        (L, A) sum and number of the readings behind the fingerprints per (location, AP).
    models : mapping of str to (numpy.ndarray, numpy.ndarray)
        Per model, its ``(sum, count)`` on the same grid.
    in_pool : bool, default=True
        The models' readings are part of the pool (a server's accepted binds; False for
        binds held back only to calibrate, as in ``oil eval calibration``).
    max_difference : float, default=MAX_PAIR_DIFFERENCE_DB
        Pairs differing by more than this (dB) are excluded (§4.4.1).
    min_pairs : int, default=20
        A model with fewer usable pairs keeps the identity (in ``uncalibrated_``).
    slope : bool, default=False
        Fit ``beta`` too (else an offset only).

    Returns
    -------
    DeviceCalibration
        Fitted: ``transforms_``, ``pairs_`` (usable pairs per model), ``uncalibrated_``.

    Examples
    --------
    >>> a = np.random.default_rng(0).uniform(-90, -40, (4, 5))
    >>> b, ones = a - 6.0, np.ones_like(a)  # model b reads 6 dB lower
    >>> cal = fit_to_fingerprints(a + b, 2 * ones, {"a": (a, ones), "b": (b, ones)}, min_pairs=5)
    >>> {m: round(t.alpha, 3) for m, t in cal.transforms_.items()}  # onto their mean
    {'a': -3.0, 'b': 3.0}
    """
    psum = np.asarray(pool_sum, dtype=float)
    pcnt = np.asarray(pool_count, dtype=float)
    self = DeviceCalibration(
        reference="fingerprints", max_difference=max_difference, min_pairs=min_pairs, slope=slope
    )
    self.reference_ = "fingerprints"
    self.transforms_ = {}
    self.pairs_ = {}
    uncal = []
    with np.errstate(invalid="ignore", divide="ignore"):
        target = np.where(pcnt > 0, psum / pcnt, np.nan)
        for m in sorted(models):
            msum, mcnt = (np.asarray(a, dtype=float) for a in models[m])
            mine = np.where(mcnt > 0, msum / mcnt, np.nan)
            others = pcnt - mcnt if in_pool else pcnt
            ok = (mcnt > 0) & (others > 0)
            ok &= np.abs(mine - target) <= max_difference
            n = int(ok.sum())
            self.pairs_[m] = n
            if n < min_pairs:
                uncal.append(m)
                continue
            self.transforms_[m] = fit_linear_calibration(
                mine[ok], target[ok], max_difference=max_difference, slope=slope
            )
    self.uncalibrated_ = uncal
    return self
