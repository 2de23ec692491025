"""WiFi along simulated walks, and the per-room fingerprints an organic deployment would hold.

* :func:`scans_along`: a phone scanning every few seconds while its user walks a simulated
  trajectory; each scan is what :class:`~oil.sim.rf.RFModel` (multi-wall path loss,
  correlated shadowing, per-scan fading) gives at the position where it was measured, as
  the user's :class:`~oil.sim.devices.DeviceModel` reports it, delivered after a latency.
* :func:`room_fingerprints`: organic room binds (chapter 3) on the same building — a room
  drawn uniformly per bind, one random device model each, scans at random points of the
  room (:class:`~oil.sim.organic.OrganicSimulation`), a share ``p_error`` claimed for a
  wrong room (as users do) — into the service's per-room
  :class:`~oil.fingerprint.database.FingerprintDB`; plus one held-out bind per room, for
  calibration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oil.fingerprint.database import FingerprintDB
from oil.floorplan.model import Building
from oil.sim.devices import DeviceModel
from oil.sim.rf import RFModel

__all__ = ["RoomBinds", "room_fingerprints", "scans_along"]

Scan = dict[str, float]


def scans_along(
    t: np.ndarray,
    xy: np.ndarray,
    level: np.ndarray,
    rf: RFModel,
    device: DeviceModel,
    rng: np.random.Generator,
    *,
    interval_s: tuple[float, float] = (2.0, 4.0),
    latency_s: tuple[float, float] = (0.2, 1.2),
) -> list[tuple[float, Scan]]:
    """Scans ``(time reported, {ap: dBm})`` along a trajectory sampled at ``t``.

    Scans are reported every ``interval_s`` (uniform) seconds; each was measured
    ``latency_s`` (uniform) earlier, at the trajectory's position then.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Times of the trajectory's samples (s, increasing).
    xy : ndarray, shape (n, 2)
        Positions (m) at ``t``.
    level : ndarray, shape (n,)
        Floor index at ``t`` (interpolated and rounded between samples).
    rf : RFModel
        The building's radio model.
    device : DeviceModel
        The phone that reports the scans (its offset, noise and detection floor).
    rng : numpy.random.Generator
        The random stream of the scan times, the latencies, the fading and the device.
    interval_s : tuple of float, default=(2.0, 4.0)
        Range of the time between reported scans (s).
    latency_s : tuple of float, default=(0.2, 1.2)
        Range of the time a scan is measured before it is reported (s).

    Returns
    -------
    list of (float, dict)
        ``(time reported, {ap id: dBm})`` in time order, the APs the device detected.

    Examples
    --------
    >>> from oil.sim.building import generate_office_building
    >>> from oil.sim.devices import THESIS_DEVICES
    >>> from oil.sim.rf import RFModel, place_access_points
    >>> b = generate_office_building(seed=1, floors=2, rooms_per_side=1, stairwells=1)
    >>> rf = RFModel(b, place_access_points(b, per_floor=2, seed=0), seed=0)
    >>> t = np.arange(0.0, 20.0, 1 / 3)
    >>> xy = np.column_stack([np.linspace(2, 12, len(t)), np.full(len(t), 8.0)])
    >>> out = scans_along(t, xy, np.zeros(len(t), int), rf, THESIS_DEVICES["X61"],
    ...                   np.random.default_rng(0))
    >>> 5 <= len(out) <= 10, all(-110 < v < 0 for _, s in out for v in s.values())
    (True, True)
    """
    rep: list[float] = []
    at = float(rng.uniform(*interval_s))
    while at <= t[-1]:
        rep.append(at)
        at += float(rng.uniform(*interval_s))
    if not rep:
        return []
    rep_t = np.array(rep)
    meas = np.maximum(rep_t - rng.uniform(*latency_s, size=len(rep_t)), t[0])
    pts = np.column_stack([np.interp(meas, t, xy[:, 0]), np.interp(meas, t, xy[:, 1])])
    lev = np.round(np.interp(meas, t, level)).astype(int)
    true = np.empty((len(rep_t), len(rf.aps)))
    for lv in np.unique(lev):
        sel = lev == lv
        true[sel] = rf.scans(pts[sel], int(lv), rng)
    obs = device.observe(true, rf.ap_bands, rng)
    ids = rf.ap_ids
    return [
        (float(rt), {ids[j]: float(row[j]) for j in np.flatnonzero(~np.isnan(row))})
        for rt, row in zip(rep_t, obs, strict=True)
    ]


@dataclass(frozen=True, eq=False)
class RoomBinds:
    """The fingerprints of organic room binds and held-out scans with their true rooms.

    Parameters
    ----------
    db : FingerprintDB
        The per-room fingerprints, under the rooms the binds *claimed*.
    n_binds : int
        Binds simulated.
    n_erroneous : int
        Binds claimed for a wrong room.
    rooms_bound : int
        Rooms with at least one bind's scans.
    rooms : int
        Rooms in the building.
    held_out_scans : list of dict
        Scans of one separate bind per room (two each), for calibration.
    held_out_rooms : list of str
        The true room of each held-out scan.

    Examples
    --------
    >>> rb = RoomBinds(FingerprintDB(), 0, 0, 0, 2, [{"ap": -60.0}], ["r1"])
    >>> rb.rooms - rb.rooms_bound, rb.held_out_rooms
    (2, ['r1'])
    """

    db: FingerprintDB
    n_binds: int
    n_erroneous: int
    rooms_bound: int
    rooms: int
    held_out_scans: list[Scan]
    held_out_rooms: list[str]


def room_fingerprints(
    building: Building,
    rf: RFModel,
    devices: dict[str, DeviceModel],
    *,
    binds_per_space: float = 3.0,
    scans_per_bind: int = 10,
    p_error: float = 0.0,
    seed: int = 0,
) -> RoomBinds:
    """Per-room fingerprints from ``binds_per_space`` x rooms organic binds (see module).

    Parameters
    ----------
    building : Building
        The building whose rooms are bound.
    rf : RFModel
        Its radio model.
    devices : dict of str to DeviceModel
        The phone models, one drawn per bind.
    binds_per_space : float, default=3.0
        Binds per room on average (rooms drawn uniformly, so some get none).
    scans_per_bind : int, default=10
        Scans per bind.
    p_error : float, default=0.0
        Probability that a bind is claimed for a wrong room.
    seed : int, default=0
        Seed of the binds.

    Returns
    -------
    RoomBinds
        The fingerprints, the bind counts and the held-out scans.

    Examples
    --------
    >>> from oil.sim.building import generate_office_building
    >>> from oil.sim.devices import THESIS_DEVICES
    >>> from oil.sim.rf import RFModel, place_access_points
    >>> b = generate_office_building(seed=1, floors=2, rooms_per_side=1, stairwells=1)
    >>> rf = RFModel(b, place_access_points(b, per_floor=2, seed=0), seed=0)
    >>> rb = room_fingerprints(b, rf, THESIS_DEVICES, binds_per_space=2, scans_per_bind=4)
    >>> rb.n_binds == 2 * rb.rooms, len(rb.held_out_scans) == 2 * rb.rooms
    (True, True)
    """
    from oil.sim.organic import OrganicSimulation
    from oil.sim.users import UserProfile

    rng = np.random.default_rng([seed, 11])
    sim = OrganicSimulation(building, rf, [], seed=seed, scans_per_bind=scans_per_bind)
    sim.rng = rng
    rooms = sim.graph.rooms
    names = sorted(devices)
    n = int(round(binds_per_space * len(rooms)))
    db = FingerprintDB()
    wrong, bound = 0, set()
    for i in range(n):
        where = rooms[int(rng.integers(len(rooms)))]
        dev = devices[names[int(rng.integers(len(names)))]]
        user = UserProfile(f"u{i}", dev, p_error=p_error)
        claimed = sim._claim(user, where)
        wrong += claimed != where
        scans = [s for s in sim.make_scans(user, where) if s]
        if scans:
            db.add_scans(claimed, scans)
            bound.add(claimed)
    held, held_rooms = [], []
    for r in rooms:  # one held-out bind per room, two scans kept
        dev = devices[names[int(rng.integers(len(names)))]]
        scans = [s for s in sim.make_scans(UserProfile("held", dev), r) if s][:2]
        held += scans
        held_rooms += [r] * len(scans)
    return RoomBinds(db, n, int(wrong), len(bound), len(rooms), held, held_rooms)
