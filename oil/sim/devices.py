"""Device models: how a phone or laptop turns true RSSI into what its scans report
(thesis chapter 4: Table 4.2 dynamic ranges, Fig. 4-5 APs per scan, Fig. 4-6 bands).

A device reports ``pivot + offset + scale * (rssi - pivot) + N(0, dispersion)`` (pivot
-70 dBm) clipped to its dynamic range
``[threshold, ceiling]``; readings below ``threshold`` are not detected; each AP is missed
with probability ``miss_rate`` per scan and a whole scan fails with ``scan_miss``; APs on
bands the device does not support are never seen.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PIVOT_DBM = -70.0


@dataclass(frozen=True)
class DeviceModel:
    """How one phone or laptop model reports true RSSI (see the module docstring).

    Parameters
    ----------
    name : str
        The model's name.
    offset : float, default=0.0
        dB added at the pivot (-70 dBm).
    scale : float, default=1.0
        Slope of the reported against the true RSSI about the pivot.
    dispersion : float, default=2.0
        Standard deviation of the per-reading noise (dB).
    threshold : float, default=-92.0
        Weakest reading reported (dBm); weaker ones are not detected.
    ceiling : float, default=-25.0
        Strongest reading reported (dBm); stronger ones are clipped.
    bands : tuple of str, default=("2.4",)
        The WiFi bands the device scans.
    miss_rate : float, default=0.1
        Per scan and AP, the probability that a heard AP is missed.
    scan_miss : float, default=0.0
        Probability that a whole scan fails (all NaN).

    Examples
    --------
    >>> d = DeviceModel("toy", offset=-5.0, dispersion=0.0, miss_rate=0.0)
    >>> bands = np.array(["2.4", "2.4", "5"])
    >>> d.observe(np.array([[-50.0, -90.0, -60.0]]), bands, np.random.default_rng(0)).tolist()
    [[-55.0, nan, nan]]

    -90 dBm becomes -95, below the threshold; the third AP is on a band it does not scan.
    """

    name: str
    offset: float = 0.0
    scale: float = 1.0
    dispersion: float = 2.0
    threshold: float = -92.0
    ceiling: float = -25.0
    bands: tuple[str, ...] = ("2.4",)
    miss_rate: float = 0.1
    scan_miss: float = 0.0

    def observe(
        self, rssi: np.ndarray, ap_bands: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        """Reported scans ``(n, n_aps)`` in dBm, NaN = not heard (a failed scan is all NaN)."""
        r = np.atleast_2d(np.asarray(rssi, dtype=float))
        out = PIVOT_DBM + self.offset + self.scale * (r - PIVOT_DBM)
        out = out + rng.normal(0.0, self.dispersion, r.shape)
        out = np.minimum(out, self.ceiling)
        heard = out >= self.threshold
        heard &= np.isin(np.asarray(ap_bands), self.bands)[None, :]
        heard &= rng.random(r.shape) >= self.miss_rate
        heard &= (rng.random(len(r)) >= self.scan_miss)[:, None]
        return np.where(heard, np.round(out), np.nan)


# Six models after the thesis's devices (Table 4.1/4.2): percentiles of Table 4.2 set the
# threshold (0 %) and ceiling (100 %); the medians set the offsets relative to the D901C;
# laptops use both bands and see about twice the APs of the tablets/phone (Fig. 4-5).
THESIS_DEVICES: dict[str, DeviceModel] = {
    "D901C": DeviceModel("D901C", 0.0, 1.00, 2.0, -92.0, -25.0, ("2.4", "5"), 0.05, 0.0),
    "EEE900A": DeviceModel("EEE900A", -9.0, 1.25, 3.0, -106.0, -41.0, ("2.4",), 0.10, 0.15),
    "X61": DeviceModel("X61", 0.0, 1.05, 2.0, -93.0, -29.0, ("2.4", "5"), 0.05, 0.0),
    "N810": DeviceModel("N810", 5.0, 0.90, 3.5, -92.0, -35.0, ("2.4",), 0.40, 0.02),
    "N810b": DeviceModel("N810b", 4.0, 0.90, 3.5, -95.0, -39.0, ("2.4",), 0.40, 0.02),
    "N95": DeviceModel("N95", 6.0, 0.85, 3.0, -90.0, -35.0, ("2.4",), 0.45, 0.05),
}


def aps_per_scan(scans: np.ndarray) -> float:
    """Mean number of APs heard per (non-failed) scan (Fig. 4-5).

    Parameters
    ----------
    scans : ndarray, shape (n, n_aps)
        Reported scans, NaN = not heard (:meth:`DeviceModel.observe`).

    Returns
    -------
    float
        The mean over the scans that heard at least one AP (0 if none did).

    Examples
    --------
    >>> aps_per_scan(np.array([[-60.0, -70.0], [-65.0, np.nan], [np.nan, np.nan]]))
    1.5
    """
    n = (~np.isnan(scans)).sum(1)
    n = n[n > 0]
    return float(n.mean()) if len(n) else 0.0
