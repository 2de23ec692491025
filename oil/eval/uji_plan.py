"""A floor plan and a bind stream from a UJIIndoorLoc-format file (issue 16: the service's
figures on UJIIndoorLoc).

:func:`uji_buildings` derives one :class:`~oil.floorplan.model.Building` per BUILDINGID:
a floor per FLOOR, a space per reference point (FLOOR, SPACEID and RELATIVEPOSITION, named
``"<floor>-<space>-<relpos>"``) whose centroid is the mean position of its scans (as
:func:`oil.eval.uji.build_db` places it) and whose polygon is its Voronoi cell among the
floor's reference points, clipped to the floor's convex hull grown by ``margin`` metres.
:func:`uji_binds` groups the scans into binds as :meth:`UJIData.bind_ids` does (one per
reference point, user and phone), split where consecutive scans are more than
``max_seconds`` apart, in timestamp order. :func:`bssid` maps ``WAPnnn`` to a stable MAC.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely.geometry import MultiPoint, Point, Polygon
from shapely.ops import voronoi_diagram

from oil.eval.uji import UJIData
from oil.floorplan.model import Building, Floor, Space, SpaceCategory


def building_name(b: int | str) -> str:
    """The plan's name of UJIIndoorLoc building ``b``.

    Parameters
    ----------
    b : int or str
        The BUILDINGID.

    Returns
    -------
    str
        ``"uji-b<b>"``.

    Examples
    --------
    >>> building_name(0)
    'uji-b0'
    """
    return f"uji-b{b}"


def space_name(floor: int | str, space: int | str, relpos: int | str) -> str:
    """Unique in the building: ``"<floor>-<space>-<relpos>"`` (SPACEIDs repeat per floor).

    Parameters
    ----------
    floor, space, relpos : int or str
        The FLOOR, SPACEID and RELATIVEPOSITION of a reference point.

    Returns
    -------
    str
        The space's name.

    Examples
    --------
    >>> space_name(2, 105, 1)
    '2-105-1'
    """
    return f"{floor}-{space}-{relpos}"


def bssid(wap: str) -> str:
    """``WAP001`` -> ``02:00:00:00:00:01`` (locally administered; the number in hex).

    Parameters
    ----------
    wap : str
        A UJIIndoorLoc AP column name, ``WAPnnn``.

    Returns
    -------
    str
        A stable MAC address for it.

    Examples
    --------
    >>> bssid("WAP001"), bssid("WAP520")
    ('02:00:00:00:00:01', '02:00:00:00:02:08')
    """
    n = int(wap.removeprefix("WAP"))
    return "02:00:00:00:" + f"{n >> 8:02x}:{n & 0xFF:02x}"


def _cells(points: np.ndarray, margin: float) -> list[Polygon]:
    """Voronoi cells of ``points`` clipped to their convex hull grown by ``margin``."""
    hull = MultiPoint([tuple(p) for p in points]).convex_hull.buffer(margin)
    if len(points) == 1:
        return [Point(points[0]).buffer(margin)]
    regions = voronoi_diagram(MultiPoint([tuple(p) for p in points]), envelope=hull).geoms
    out: list[Polygon] = []
    for p in points:
        pt = Point(p)
        cell = next((r for r in regions if r.contains(pt)), None)
        if cell is None:  # on a cell boundary (duplicate reference points): a small disk
            cell = pt.buffer(0.5)
        clipped = cell.intersection(hull)
        if not isinstance(clipped, Polygon) or clipped.is_empty:
            clipped = pt.buffer(0.5)
        out.append(clipped)
    return out


def uji_buildings(data: UJIData, *, margin: float = 5.0) -> list[Building]:
    """One building per BUILDINGID of ``data`` (see the module doc).

    Parameters
    ----------
    data : UJIData
        The scans with their reference points.
    margin : float
        How far (m) the spaces' Voronoi cells reach beyond the floor's reference points.

    Returns
    -------
    list of Building
        By BUILDINGID; a floor per FLOOR, a space per reference point.

    Examples
    --------
    >>> d = UJIData.example()  # four scans, two reference points 10 m apart
    >>> [b.name for b in uji_buildings(d)]
    ['uji-b0']
    >>> [(s.name, s.centroid) for s in uji_buildings(d)[0].floors[0].spaces]
    [('0-1-1', (0.5, 0.0)), ('0-2-1', (10.5, 0.0))]
    """
    out = []
    keys = np.c_[data.building, data.floor, data.space, data.relpos]
    uniq, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.ravel()
    cx = np.bincount(inv, weights=data.x) / np.bincount(inv)
    cy = np.bincount(inv, weights=data.y) / np.bincount(inv)
    for b in np.unique(uniq[:, 0]):
        floors = []
        for f in np.unique(uniq[uniq[:, 0] == b, 1]):
            rows = np.flatnonzero((uniq[:, 0] == b) & (uniq[:, 1] == f))
            pts = np.c_[cx[rows], cy[rows]]
            cells = _cells(pts, margin)
            spaces = tuple(
                Space(
                    space_name(uniq[r, 1], uniq[r, 2], uniq[r, 3]),
                    "ROOM",
                    SpaceCategory.ROOM,
                    (float(cx[r]), float(cy[r])),
                    cell,
                )
                for r, cell in zip(rows, cells, strict=True)
            )
            floors.append(Floor(str(f), int(f), 4.0 * int(f), spaces))
        out.append(Building(building_name(b), tuple(floors)))
    return out


@dataclass(frozen=True)
class UJIBind:
    """One bind of the replay: its scans (rows of the file) and who made it.

    Parameters
    ----------
    building, floor, space : str
        Where (:func:`building_name`, the FLOOR, :func:`space_name`).
    user, phone : int
        USERID and PHONEID.
    rows : array of int
        The bind's rows of the file, in timestamp order.

    Examples
    --------
    >>> d = UJIData.example()
    >>> b = UJIBind("uji-b0", "0", "0-2-1", 1, 8, np.array([2, 3]))
    >>> b.start(d)  # the earliest TIMESTAMP of its scans
    2
    """

    building: str
    floor: str
    space: str
    user: int
    phone: int
    rows: np.ndarray

    def start(self, data: UJIData) -> int:
        return int(data.timestamp[self.rows].min())


def uji_binds(data: UJIData, *, max_seconds: int = 3600) -> list[UJIBind]:
    """The binds of ``data`` in timestamp order (see the module doc).

    Parameters
    ----------
    data : UJIData
        The scans.
    max_seconds : int
        The longest bind; a scan more than 60 s after the previous one starts a new bind.

    Returns
    -------
    list of UJIBind
        Sorted by start time.

    Examples
    --------
    >>> d = UJIData.example()  # four scans by two users at two reference points
    >>> [(b.space, b.user, b.rows.tolist()) for b in uji_binds(d)]
    [('0-1-1', 1, [0]), ('0-1-1', 2, [1]), ('0-2-1', 1, [2]), ('0-2-1', 2, [3])]
    """
    groups = data.bind_ids()
    out = []
    for g in np.unique(groups):
        rows = np.flatnonzero(groups == g)
        rows = rows[np.argsort(data.timestamp[rows], kind="stable")]
        t = data.timestamp[rows]
        cuts = np.flatnonzero(np.diff(t) > 60) + 1  # a new visit: a new bind
        for part in np.split(rows, cuts):
            pt = data.timestamp[part]
            while len(part):  # intervals of at most max_seconds
                n = int(np.searchsorted(pt, pt[0] + max_seconds, side="right"))
                r0 = part[0]
                out.append(
                    UJIBind(
                        building_name(data.building[r0]),
                        str(data.floor[r0]),
                        space_name(data.floor[r0], data.space[r0], data.relpos[r0]),
                        int(data.user[r0]),
                        int(data.phone[r0]),
                        part[:n],
                    )
                )
                part, pt = part[n:], pt[n:]
    out.sort(key=lambda b: (b.start(data), b.building, b.space, b.user))
    return out
