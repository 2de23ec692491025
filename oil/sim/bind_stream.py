"""Synthetic bind streams for the ingestion benchmarks: busy, adjacent rooms (issue 16).

:func:`signals` is the benchmark office's radio map (a log-distance model, Eq. 2.1, with a
floor loss); :func:`adjacent_rooms` picks neighbouring rooms of one floor;
:func:`busy_adjacent_stream` is the case the filter found hardest: ``users`` people each
binding ``binds_per_user`` times to a few neighbouring rooms, a share ``p_error`` of the
binds naming another of those rooms. Readings are plain ``(bssid, dBm)`` pairs so the
stream can go through the SDK, the HTTP API or the science filter alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any

import numpy as np

from oil.floorplan.model import SpaceCategory

T0 = datetime(2026, 1, 5, tzinfo=UTC)


def signals(plan: Any, n_aps_per_floor: int = 6, seed: int = 0) -> dict[str, dict[str, float]]:
    """Per space: {bssid: mean dBm} from a log-distance model (Eq. 2.1) with a floor loss.

    Parameters
    ----------
    plan : Building
        The floor plan; access points are placed at random within each floor's spaces.
    n_aps_per_floor : int
        Access points per floor.
    seed : int
        Seed of the placement and of the 3 dB shadowing.

    Returns
    -------
    dict of str to dict of str to float
        Per space name, the mean RSSI (dBm) of each access point heard above -92 dBm.

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> sig = signals(Building.example(), n_aps_per_floor=2)
    >>> sorted(sig), sorted(sig["R1"])
    (['C', 'R1', 'R2', 'X'], ['0a:00:00:00:00:00', '0a:00:00:00:00:01'])
    """
    rng = np.random.default_rng(seed)
    aps = []
    for fi, f in enumerate(plan.floors):
        xy = np.array([s.centroid for s in f.spaces])
        lo, hi = xy.min(0), xy.max(0)
        for k in range(n_aps_per_floor):
            aps.append((f"0a:00:00:00:{fi:02x}:{k:02x}", fi, lo + (hi - lo) * rng.random(2)))
    out = {}
    for fi, f in enumerate(plan.floors):
        for s in f.spaces:
            c = np.asarray(s.centroid)
            sig = {}
            for b, af, p in aps:
                d = max(float(np.linalg.norm(c - p)), 1.0)
                rssi = -35 - 30 * np.log10(d) - 15 * abs(af - fi) + rng.normal(0, 3)
                if rssi > -92:
                    sig[b] = rssi
            out[s.name] = sig
    return out


def adjacent_rooms(plan: Any, n: int, floor: int = 0) -> list[str]:
    """The first room (category ROOM) of ``floor`` and its ``n - 1`` nearest rooms of the
    same floor by centroid distance: neighbouring rooms, all within the filter's radius.

    Parameters
    ----------
    plan : Building
        The floor plan.
    n : int
        Number of rooms; a ``ValueError`` when the floor has fewer.
    floor : int
        Index of the floor.

    Returns
    -------
    list of str
        Room names, nearest to the first room first (the first room itself leads).

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> adjacent_rooms(Building.example(), 2)
    ['R1', 'R2']
    """
    rooms = [s for s in plan.floors[floor].spaces if s.category is SpaceCategory.ROOM]
    if len(rooms) < n:
        raise ValueError(f"floor {floor} has {len(rooms)} rooms, {n} asked")
    c0 = np.asarray(rooms[0].centroid)
    rooms.sort(key=lambda s: float(np.linalg.norm(np.asarray(s.centroid) - c0)))
    return [s.name for s in rooms[:n]]


@dataclass(frozen=True)
class StreamBind:
    """One bind of a stream: who sends it, the space it names and the one it was made in.

    Attributes
    ----------
    k : int
        Position in the stream.
    user : int
        Index of the sending user.
    claimed, true : str
        The space the bind names, and the space the user was really in.
    start : datetime.datetime
        When the bind starts.
    seconds : int
        Nominal duration (one scan per second).
    scans : tuple of tuple of (str, float)
        The scans, each a tuple of ``(bssid, dBm)`` readings.

    Examples
    --------
    >>> b = StreamBind(0, 0, "R1", "R2", T0, 1, ((("0a:00:00:00:00:00", -60.0),),))
    >>> b.wrong
    True
    """

    k: int
    user: int
    claimed: str
    true: str
    start: datetime
    seconds: int
    scans: tuple[tuple[tuple[str, float], ...], ...]

    @property
    def wrong(self) -> bool:
        return self.claimed != self.true


def busy_adjacent_stream(
    plan: Any,
    *,
    rooms: int = 4,
    users: int = 8,
    binds_per_user: int = 200,
    p_error: float = 0.1,
    scans: int = 3,
    aps: int = 12,
    seed: int = 1,
) -> list[StreamBind]:
    """``users x binds_per_user`` binds to ``rooms`` adjacent rooms, in time order (users
    interleaved), a share ``p_error`` naming another of the rooms than the true one.

    Every bind carries ``scans`` scans of the true room's ``aps`` strongest access points
    (2 dB of noise a reading, 10 % of readings missed), as :mod:`bench.bench_ingest` does.

    Parameters
    ----------
    plan : Building
        The floor plan (its radio map comes from :func:`signals`).
    rooms : int
        Number of adjacent rooms (:func:`adjacent_rooms`).
    users, binds_per_user : int
        Senders and binds each; bind ``k`` comes from user ``k % users``, 10 s after ``k - 1``.
    p_error : float
        Probability that a bind names another of the rooms.
    scans, aps : int
        Scans per bind and access points per scan (before misses).
    seed : int
        Random seed.

    Returns
    -------
    list of StreamBind
        The stream in time order.

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> st = busy_adjacent_stream(Building.example(), rooms=2, users=2, binds_per_user=5)
    >>> len(st), [b.user for b in st[:4]], len(st[0].scans), str(st[1].start - st[0].start)
    (10, [0, 1, 0, 1], 3, '0:00:10')
    """
    sig = signals(plan)
    names = adjacent_rooms(plan, rooms)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(users * binds_per_user):
        true = names[int(rng.integers(len(names)))]
        claim = true
        if rng.random() < p_error:
            claim = str(rng.choice([n for n in names if n != true]))
        top = sorted(sig[true].items(), key=lambda kv: -kv[1])[:aps]
        sc = tuple(
            tuple(
                (b, float(np.clip(v + rng.normal(0, 2), -100, -20)))
                for b, v in top
                if rng.random() > 0.1
            )
            for _ in range(scans)
        )
        out.append(StreamBind(k, k % users, claim, true, T0 + timedelta(seconds=10 * k), scans, sc))
    return out


def rejection_scores(wrong: np.ndarray, rejected: np.ndarray) -> tuple[float, float]:
    """(precision, recall) of rejection against the known wrong binds (1.0 when empty).

    Parameters
    ----------
    wrong : numpy.ndarray of bool
        Per bind, whether it named a wrong space.
    rejected : numpy.ndarray of bool
        Per bind, whether the filter rejected it.

    Returns
    -------
    tuple of float
        Precision (share of rejections that were wrong) and recall (share of wrong binds
        rejected).

    Examples
    --------
    >>> import numpy as np
    >>> rejection_scores(np.array([True, False, True]), np.array([True, True, False]))
    (0.5, 0.5)
    """
    tp = int((wrong & rejected).sum())
    precision = tp / int(rejected.sum()) if rejected.any() else 1.0
    recall = tp / int(wrong.sum()) if wrong.any() else 1.0
    return precision, recall
