"""WiFi propagation on a floor plan: multi-wall log-distance path loss with correlated
shadowing and per-scan fading (thesis Eq. 2.1, extended).

    P_i = P_0 - 10 gamma log10(d_i / d_0) - L_w * walls - L_f * floors + X_shadow + X_fade

* ``walls`` = space boundaries crossed by the straight path AP → point (sampled along the
  path: number of changes of containing space), ``floors`` = |level difference|;
* ``X_shadow`` ~ log-normal shadowing (Gaussian in dB), spatially correlated: a Gaussian
  random field per AP on a grid (white noise smoothed by a Gaussian kernel of
  ``shadow_corr`` metres, rescaled to ``shadow_sigma``), fixed per deployment;
* ``X_fade`` ~ N(0, fading_sigma) independently per scan and AP;
* two bands: 5 GHz has a lower P_0 and larger wall and floor losses than 2.4 GHz.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from scipy.ndimage import gaussian_filter

from oil.floorplan.model import Building

BANDS = ("2.4", "5")


@dataclass(frozen=True)
class BandParams:
    """Path-loss parameters of one WiFi band.

    Parameters
    ----------
    p0 : float
        Received power at 1 m (dBm).
    gamma : float
        Path-loss exponent.
    wall_loss : float
        Loss per wall crossed (dB).
    floor_loss : float
        Loss per floor crossed (dB).

    Examples
    --------
    >>> DEFAULT_BANDS["5"].wall_loss > DEFAULT_BANDS["2.4"].wall_loss
    True
    """

    p0: float  # dBm at d0 = 1 m
    gamma: float  # path-loss exponent
    wall_loss: float  # dB per wall
    floor_loss: float  # dB per floor


DEFAULT_BANDS = {
    "2.4": BandParams(p0=-38.0, gamma=2.2, wall_loss=3.5, floor_loss=15.0),
    "5": BandParams(p0=-45.0, gamma=2.4, wall_loss=6.0, floor_loss=22.0),
}


@dataclass(frozen=True)
class AccessPoint:
    """One simulated access point.

    Parameters
    ----------
    id : str
        Its BSSID.
    xy : tuple of float
        Position in plan metres.
    level : int
        Floor level it is on.
    band : {"2.4", "5"}
        WiFi band.
    tx_offset : float
        Transmit-power difference from the band's ``p0`` (dB).

    Examples
    --------
    >>> AccessPoint("0a:00:00:00:00:01", (3.0, 4.0), level=0, band="5").band
    '5'
    """

    id: str
    xy: tuple[float, float]
    level: int
    band: str = "2.4"
    tx_offset: float = 0.0  # per-AP transmit-power difference (dB)


def place_access_points(
    building: Building, per_floor: int = 6, dual_band: float = 0.8, seed: int = 0
) -> list[AccessPoint]:
    """APs spread over each floor's extent (stratified along x); a fraction also on 5 GHz.

    Parameters
    ----------
    building : Building
        The building whose floors get access points.
    per_floor : int, default=6
        Access points per floor (one per x stratum, at a random y).
    dual_band : float, default=0.8
        Share of them that also radiate on 5 GHz (a second AP at the same place).
    seed : int, default=0
        Seed of the positions, transmit-power offsets and bands.

    Returns
    -------
    list of AccessPoint
        Ids ``{floor}-ap{k}-24`` (2.4 GHz) and ``{floor}-ap{k}-5`` (5 GHz).

    Examples
    --------
    >>> from oil.sim.building import generate_office_building
    >>> b = generate_office_building(seed=1, floors=2, rooms_per_side=1)
    >>> [a.id for a in place_access_points(b, per_floor=2, seed=0)][:3]
    ['F1-ap0-24', 'F1-ap0-5', 'F1-ap1-24']
    """
    rng = np.random.default_rng(seed)
    aps: list[AccessPoint] = []
    for f in building.floors:
        xy = f.centroids()
        lo, hi = xy.min(0), xy.max(0)
        for k in range(per_floor):
            x = lo[0] + (k + rng.uniform(0.2, 0.8)) * (hi[0] - lo[0]) / per_floor
            y = rng.uniform(lo[1], hi[1])
            tx = float(rng.normal(0, 2))
            aps.append(AccessPoint(f"{f.name}-ap{k}-24", (x, y), f.level, "2.4", tx))
            if rng.random() < dual_band:
                aps.append(AccessPoint(f"{f.name}-ap{k}-5", (x, y), f.level, "5", tx))
    return aps


class RFModel:
    """Mean RSSI and noisy scans for points of a building.

    Parameters
    ----------
    building : Building
    aps : list of AccessPoint
    bands : dict band -> BandParams
    shadow_sigma : float, default=4.0
        Std of the shadowing field (dB).
    shadow_corr : float, default=6.0
        Correlation length of the shadowing (metres, Gaussian kernel std).
    fading_sigma : float, default=2.5
        Per-scan fading std (dB).
    grid : float, default=1.0
        Resolution of the shadowing field (metres).
    floor_height : float, default=3.5
    seed : int, default=0

    Examples
    --------
    >>> from oil.sim.building import generate_office_building
    >>> b = generate_office_building(seed=1, floors=2, rooms_per_side=1)
    >>> rf = RFModel(b, place_access_points(b, per_floor=2, seed=0), seed=0)
    >>> m = rf.mean_rssi(np.array([[5.0, 8.0]]), 0)  # a point on the first floor
    >>> m.shape, rf.ap_ids[int(np.argmax(m))]  # loudest: the near AP of its own floor
    ((1, 8), 'F1-ap0-24')
    """

    def __init__(
        self,
        building: Building,
        aps: list[AccessPoint],
        bands: dict[str, BandParams] | None = None,
        shadow_sigma: float = 4.0,
        shadow_corr: float = 6.0,
        fading_sigma: float = 2.5,
        grid: float = 1.0,
        floor_height: float = 3.5,
        seed: int = 0,
    ) -> None:
        self.building = building
        self.aps = list(aps)
        self.bands = bands or DEFAULT_BANDS
        self.shadow_sigma = shadow_sigma
        self.shadow_corr = shadow_corr
        self.fading_sigma = fading_sigma
        self.grid = grid
        self.floor_height = floor_height
        rng = np.random.default_rng(seed)
        allxy = np.vstack([f.centroids() for f in building.floors if f.spaces])
        polys = [s.polygon for f in building.floors for s in f.spaces if s.polygon is not None]
        if polys:
            b = shapely.bounds(np.array(polys, dtype=object))
            lo, hi = b[:, :2].min(0), b[:, 2:].max(0)
        else:
            lo, hi = allxy.min(0), allxy.max(0)
        self.origin = lo - 5.0
        shape = np.ceil((hi + 5.0 - self.origin) / grid).astype(int) + 1
        self._levels = {f.level: f for f in building.floors}
        # one field per (AP, floor level): shadowing differs between floors
        n_lv = len(building.floors)
        noise = rng.normal(size=(len(self.aps), n_lv, *shape))
        field = gaussian_filter(noise, sigma=(0, 0, shadow_corr / grid, shadow_corr / grid))
        sd = field.reshape(len(self.aps), n_lv, -1).std(axis=2)[..., None, None]
        self.shadow = field / np.where(sd > 0, sd, 1.0) * shadow_sigma
        self._level_index = {f.level: i for i, f in enumerate(building.floors)}
        self._polys = {
            f.level: (
                np.array([s.polygon for s in f.spaces if s.polygon is not None], dtype=object)
            )
            for f in building.floors
        }

    @property
    def ap_ids(self) -> tuple[str, ...]:
        return tuple(a.id for a in self.aps)

    @property
    def ap_bands(self) -> np.ndarray:
        return np.array([a.band for a in self.aps])

    def walls_crossed(self, points: np.ndarray, level: int, samples: int = 40) -> np.ndarray:
        """(n, n_aps) number of space-boundary changes along AP → point on ``level``
        (APs on other floors: counted on the point's floor from the AP's xy)."""
        pts = np.atleast_2d(points).astype(float)
        polys = self._polys.get(level)
        ap_xy = np.array([a.xy for a in self.aps])
        if polys is None or len(polys) == 0:
            return np.zeros((len(pts), len(self.aps)), dtype=int)
        t = np.linspace(0.0, 1.0, samples)
        path = (
            ap_xy[None, :, None, :]
            + (pts[:, None, None, :] - ap_xy[None, :, None, :]) * t[None, None, :, None]
        )
        flat = path.reshape(-1, 2)
        which = np.full(len(flat), -1)
        for k, poly in enumerate(polys):
            inside = shapely.contains_xy(poly, flat[:, 0], flat[:, 1])
            which[inside & (which < 0)] = k
        which3 = which.reshape(len(pts), len(self.aps), samples)
        valid = which3 >= 0
        change = (which3[..., 1:] != which3[..., :-1]) & valid[..., 1:] & valid[..., :-1]
        # leaving a space into a gap and entering another counts as one wall
        gap = valid[..., :-1] & ~valid[..., 1:]
        return change.sum(-1) + gap.sum(-1)

    def _shadow_at(self, points: np.ndarray, level: int) -> np.ndarray:
        ij = np.rint((np.atleast_2d(points) - self.origin) / self.grid).astype(int)
        ij = np.clip(ij, 0, np.array(self.shadow.shape[2:]) - 1)
        li = self._level_index[level]
        return self.shadow[:, li, ij[:, 0], ij[:, 1]].T

    def mean_rssi(self, points: np.ndarray, level: int) -> np.ndarray:
        """(n, n_aps) mean RSSI in dBm: Eq. 2.1 + walls + floors + shadowing."""
        pts = np.atleast_2d(points).astype(float)
        ap_xy = np.array([a.xy for a in self.aps])
        dz = (np.array([a.level for a in self.aps]) - level) * self.floor_height
        d = np.sqrt(((pts[:, None, :] - ap_xy[None]) ** 2).sum(-1) + dz[None] ** 2)
        d = np.maximum(d, 1.0)
        p0 = np.array([self.bands[a.band].p0 + a.tx_offset for a in self.aps])
        gamma = np.array([self.bands[a.band].gamma for a in self.aps])
        lw = np.array([self.bands[a.band].wall_loss for a in self.aps])
        lf = np.array([self.bands[a.band].floor_loss for a in self.aps])
        walls = self.walls_crossed(pts, level)
        floors = np.abs(dz / self.floor_height)
        rssi = p0 - 10.0 * gamma * np.log10(d) - lw * walls - lf * floors  # Eq. 2.1 + losses
        return rssi + self._shadow_at(pts, level)

    def scans(self, points: np.ndarray, level: int, rng: np.random.Generator) -> np.ndarray:
        """(n, n_aps) true RSSI of one scan per point: mean plus per-scan fading."""
        m = self.mean_rssi(points, level)
        return m + rng.normal(0.0, self.fading_sigma, m.shape)
