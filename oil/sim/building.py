"""A deterministic sample office building (issue 2 §4): the demo's and the tests' floor plan.

Every floor shares one rectilinear footprint (x east, y north, metres)::

    y
    ^  +------+------+-----+------+------+---- ... ---+-----------+-----------+
    |  | M LAV| F LAV|SHAFT| room | room |            |  open NW  |  open NE  |
    |  |      |      |JANCL|      |      |            |           |           |
    |  +--D---+--D---+--D--+--D---+--D---+---- ... ---+           |           |
    |  | corridor segment 1  (CORR)   |  segment 2 (P CIRC) ...   | - - - - - |
    |  +--D---+--D---+--D--+--D---+--D---+---- ... ---+           |           |
    |  |STAIR | ELEV | ELEC| room | room |            |  open SW  |  open SE  |
    |  |      | U/M  |     |      |      |            |           |           |
    +--+------+------+-----+------+------+---- ... ---+-----------+-----------+--> x

* a central corridor (~2 m wide) split into segments (``CORR``/``P CIRC``) joined by implicit
  portals over their whole shared edge;
* rooms on both sides (OFF, CONF, CLASS, RES LO, STUDY, SECY/R, OFF SV, RS LAB, and one
  unclassified STOR per floor), widths 3-6 m, depths 5-7 m, each with a door (explicit portal
  pair) onto the corridor; some neighbouring rooms share an inner door;
* an open area at the east end (LOBBY on the ground floor, LOUNGE/EXHIB/RECREA above) split into
  a 2x2 grid of subspaces with implicit portals, reached from the corridor's end;
* a stairwell and a lift at the west end, aligned on every floor: stairs link consecutive
  floors (UP/DOWN), the lift links to every floor it stops at; optionally (``stairwells=2``)
  a second stairwell and a pantry (FOOD) at the east end of the corridor;
* lavatories (M LAV, F LAV), and inaccessible spaces: ELEC and JAN CL with doors, SHAFT and the
  lift machine room (U/M) without.

Floors are ``floor_height`` (3.5 m) apart. Door positions agree on both contours of a wall
(they are computed from one world point), polygons are valid rectangles, and spaces only touch.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from shapely.geometry import Polygon

from oil.floorplan.categories import categorize
from oil.floorplan.model import Building, Direction, Floor, Portal, PortalKind, Space
from oil.floorplan.validation import locate_on_contour

ROOM_TYPES = (
    "OFF",
    "OFF",
    "OFF",
    "OFF",
    "CONF",
    "CONF",
    "CLASS",
    "RES LO",
    "RES LO",
    "STUDY",
    "SECY/R",
    "OFF SV",
    "RS LAB",
)
OPEN_TYPES_UPPER = ("LOUNGE", "LOUNGE", "EXHIB", "RECREA", "LAB SP")
GRID = 0.05  # room boundaries snap to 5 cm


@dataclass(frozen=True, slots=True)
class _Box:
    name: str
    type_code: str
    x0: float
    y0: float
    x1: float
    y1: float

    def polygon(self) -> Polygon:
        return Polygon(
            [(self.x0, self.y0), (self.x1, self.y0), (self.x1, self.y1), (self.x0, self.y1)]
        )


def _snap(v: float) -> float:
    return round(round(v / GRID) * GRID, 6)


def _partition(
    rng: np.random.Generator, start: float, length: float, n: int, jitter: float = 0.35
) -> list[float]:
    """n widths summing to ``length``, each within ``length / n ± 2 * jitter`` m (zero-sum
    perturbations), boundaries snapped to GRID; returns the n + 1 boundaries."""
    u = rng.uniform(-jitter, jitter, n)
    w = length / n + (u - u.mean())
    edges = start + np.concatenate([[0.0], np.cumsum(w)])
    out = [_snap(e) for e in edges]
    out[0], out[-1] = _snap(start), _snap(start + length)
    return out


class _Floor:
    def __init__(self, level: int, prefix: str) -> None:
        self.level = level
        self.prefix = prefix
        self.boxes: list[_Box] = []
        self.portals: list[Portal] = []
        self._contours: dict[str, np.ndarray] = {}
        self._n = 0

    def name(self, tag: str) -> str:
        return f"{self.prefix}{self.level + 1}-{tag}"

    def room_name(self) -> str:
        self._n += 1
        return self.name(f"{self._n:02d}")

    def add(self, box: _Box) -> _Box:
        self.boxes.append(box)
        self._contours[box.name] = np.asarray(box.polygon().exterior.coords)[:-1]
        return box

    def door(self, a: _Box, b: _Box, point: tuple[float, float]) -> None:
        """An explicit portal pair at ``point`` on the wall shared by ``a`` and ``b``."""
        for s, t in ((a, b), (b, a)):
            e, param, d = locate_on_contour(self._contours[s.name], np.asarray(point))
            assert d < 1e-9, (s.name, point)
            self.portals.append(
                Portal(s.name, t.name, PortalKind.EXPLICIT, edge_index=e, param=param)
            )

    def opening(self, a: _Box, b: _Box, p: tuple[float, float], q: tuple[float, float]) -> None:
        """An implicit portal pair over the segment p-q of the boundary shared by a and b."""
        mid = (0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1]))
        for s, t in ((a, b), (b, a)):
            c = self._contours[s.name]
            e, _, d = locate_on_contour(c, np.asarray(mid))
            assert d < 1e-9, (s.name, mid)
            u, v = c[e], c[(e + 1) % len(c)]
            uv = v - u
            tp = float((np.asarray(p) - u) @ uv / (uv @ uv))
            tq = float((np.asarray(q) - u) @ uv / (uv @ uv))
            lo, hi = sorted((min(max(tp, 0.0), 1.0), min(max(tq, 0.0), 1.0)))
            self.portals.append(
                Portal(
                    s.name, t.name, PortalKind.IMPLICIT, edge_index=e, min_param=lo, max_param=hi
                )
            )


@dataclass(frozen=True, slots=True)
class _Footprint:
    y_c0: float
    y_c1: float
    y_top: float
    core: float
    row: float
    x_open: float
    x_mid: float
    x_end: float
    y_split: float
    n_seg: int
    east: float = 0.0


def _door_x(rng: np.random.Generator, x0: float, x1: float, cuts: list[float]) -> float:
    """A door position on [x0, x1], kept 0.6 m off any corridor split."""
    x = _snap(0.5 * (x0 + x1) + float(rng.uniform(-0.25, 0.25)) * (x1 - x0 - 1.6))
    near = [c for c in cuts if abs(c - x) < 0.6]
    if near:
        c = near[0]
        x = _snap(0.5 * (x0 + c) if c - x0 > x1 - c else 0.5 * (c + x1))
    return x


def _build_floor(
    level: int,
    prefix: str,
    rng: np.random.Generator,
    fp: _Footprint,
    rooms_per_side: int,
    inner_door_prob: float,
) -> _Floor:
    y_c0, y_c1, y_top, core, row = fp.y_c0, fp.y_c1, fp.y_top, fp.core, fp.row
    x_open, n_seg = fp.x_open, fp.n_seg
    fl = _Floor(level, prefix)
    south = _partition(rng, core, row, rooms_per_side)
    north = _partition(rng, core, row, rooms_per_side)
    # corridor segments split at south-row boundaries nearest to equal lengths
    cands = np.asarray([0.0, 3.5, 6.0, *south, x_open])
    cuts = sorted(
        {float(cands[np.argmin(np.abs(cands - x_open * k / n_seg))]) for k in range(1, n_seg)}
        - {0.0, x_open}
    )
    xs = [0.0, *cuts, x_open]
    segs = []
    for k in range(len(xs) - 1):
        t = "CORR" if k == 0 else str(rng.choice(["P CIRC", "CORR"]))
        segs.append(fl.add(_Box(fl.name(f"C{k + 1}"), t, xs[k], y_c0, xs[k + 1], y_c1)))
    for a, b in itertools.pairwise(segs):
        fl.opening(a, b, (a.x1, y_c0), (a.x1, y_c1))

    def to_corridor(box: _Box, y: float) -> None:
        x = _door_x(rng, box.x0, box.x1, xs[1:-1])
        seg = next(s for s in segs if s.x0 < x < s.x1)
        fl.door(box, seg, (x, y))

    # service core (south): stair, lift (+ machine room behind), electrical closet
    stair = fl.add(_Box(fl.name("S1"), "STAIR", 0.0, 0.0, 3.5, y_c0))
    elev = fl.add(_Box(fl.name("E1"), "ELEV", 3.5, y_c0 - 2.5, 6.0, y_c0))
    fl.add(_Box(fl.name("U1"), "U/M", 3.5, 0.0, 6.0, y_c0 - 2.5))
    elec = fl.add(_Box(fl.name("X1"), "ELEC", 6.0, 0.0, core, y_c0))
    for b in (stair, elev, elec):
        to_corridor(b, y_c0)
    # service core (north): lavatories, janitor closet with a shaft behind
    mlav = fl.add(_Box(fl.name("L1"), "M LAV", 0.0, y_c1, 3.0, y_top))
    flav = fl.add(_Box(fl.name("L2"), "F LAV", 3.0, y_c1, 6.0, y_top))
    jan = fl.add(_Box(fl.name("J1"), "JAN CL", 6.0, y_c1, core, y_c1 + 2.5))
    fl.add(_Box(fl.name("H1"), "SHAFT", 6.0, y_c1 + 2.5, core, y_top))
    for b in (mlav, flav, jan):
        to_corridor(b, y_c1)
    # rooms
    types = [str(t) for t in rng.choice(ROOM_TYPES, size=2 * rooms_per_side)]
    types[int(rng.integers(2 * rooms_per_side))] = "STOR"  # unclassified: category Other
    rooms_s = [
        fl.add(_Box(fl.room_name(), types[k], south[k], 0.0, south[k + 1], y_c0))
        for k in range(rooms_per_side)
    ]
    rooms_n = [
        fl.add(_Box(fl.room_name(), types[rooms_per_side + k], north[k], y_c1, north[k + 1], y_top))
        for k in range(rooms_per_side)
    ]
    for b in rooms_s:
        to_corridor(b, y_c0)
    for b in rooms_n:
        to_corridor(b, y_c1)
    for side, (y0, y1) in ((rooms_s, (0.0, y_c0)), (rooms_n, (y_c1, y_top))):
        for a, b in itertools.pairwise(side):
            if rng.random() < inner_door_prob:
                fl.door(a, b, (a.x1, _snap(y0 + 0.3 * (y1 - y0))))
    if fp.east:  # east core: a second stairwell and a pantry
        x_e = _snap(core + row)
        to_corridor(fl.add(_Box(fl.name("S2"), "STAIR", x_e, 0.0, x_open, y_c0)), y_c0)
        to_corridor(fl.add(_Box(fl.name("K1"), "FOOD", x_e, y_c1, x_open, y_top)), y_c1)
    _open_area(fl, rng, fp, segs[-1])
    return fl


def _open_area(fl: _Floor, rng: np.random.Generator, fp: _Footprint, corridor_end: _Box) -> None:
    """The open area: 2x2 subspaces (a lobby on the ground floor), the western ones open
    onto the corridor's end."""
    x_open, x_mid, x_end, y_split = fp.x_open, fp.x_mid, fp.x_end, fp.y_split
    y_c0, y_c1, y_top = fp.y_c0, fp.y_c1, fp.y_top
    ot = "LOBBY" if fl.level == 0 else str(rng.choice(OPEN_TYPES_UPPER))
    sw = fl.add(_Box(fl.name("A.a"), ot, x_open, 0.0, x_mid, y_split))
    se = fl.add(_Box(fl.name("A.b"), ot, x_mid, 0.0, x_end, y_split))
    nw = fl.add(_Box(fl.name("A.c"), ot, x_open, y_split, x_mid, y_top))
    ne = fl.add(_Box(fl.name("A.d"), ot, x_mid, y_split, x_end, y_top))
    fl.opening(sw, se, (x_mid, 0.0), (x_mid, y_split))
    fl.opening(nw, ne, (x_mid, y_split), (x_mid, y_top))
    fl.opening(sw, nw, (x_open, y_split), (x_mid, y_split))
    fl.opening(se, ne, (x_mid, y_split), (x_end, y_split))
    fl.opening(corridor_end, sw, (x_open, y_c0), (x_open, y_split))
    fl.opening(corridor_end, nw, (x_open, y_split), (x_open, y_c1))


def _vertical_portals(built: list[_Floor], stairs: list[str]) -> None:
    """Stairs between consecutive floors, the lift from every floor to every other."""
    for k, fl in enumerate(built):
        here_e = fl.name("E1")
        for j, other in enumerate(built):
            if j == k:
                continue
            d = Direction.UP if j > k else Direction.DOWN
            if abs(j - k) == 1:
                fl.portals.extend(
                    Portal(fl.name(t), other.name(t), PortalKind.STAIR, d) for t in stairs
                )
            fl.portals.append(Portal(here_e, other.name("E1"), PortalKind.ELEVATOR, d))


def _floor(fl: _Floor, floor_height: float) -> Floor:
    """The Floor of a drafted one: rectangles as spaces (two triangles each), portals
    grouped by source space as the thesis XML lists them."""
    spaces = [
        Space(
            name=b.name,
            type_code=b.type_code,
            category=categorize(b.type_code),
            centroid=(0.5 * (b.x0 + b.x1), 0.5 * (b.y0 + b.y1)),
            polygon=b.polygon(),
            triangles=((0, 1, 2), (0, 2, 3)),
        )
        for b in fl.boxes
    ]
    order = {b.name: k for k, b in enumerate(fl.boxes)}
    portals = sorted(fl.portals, key=lambda p: order[p.source])
    return Floor(
        name=f"F{fl.level + 1}",
        level=fl.level,
        elevation=fl.level * floor_height,
        spaces=tuple(spaces),
        portals=tuple(portals),
    )


def generate_office_building(
    seed: int = 0,
    floors: int = 3,
    rooms_per_side: int = 6,
    *,
    name: str = "OIL Sample Office",
    prefix: str = "B",
    floor_height: float = 3.5,
    corridor_width: float = 2.0,
    inner_door_prob: float = 0.3,
    stairwells: int = 1,
) -> Building:
    """Generate the sample office building (see the module docstring).

    Parameters
    ----------
    seed : int, default 0
        Everything random (room widths and types, depths, open-area width) derives from it.
    floors : int, default 3
    rooms_per_side : int, default 6
        Rooms on each side of the corridor, per floor (besides the service core).
    floor_height : float, default 3.5
        Elevation step between floors (m).
    corridor_width : float, default 2.0
    inner_door_prob : float, default 0.3
        Chance that two neighbouring rooms also share an inner door.
    stairwells : {1, 2}, default 1
        With 2, an east core is added before the open area: a second stairwell (south, ``S2``)
        and a pantry (``FOOD``, north), 3.5 m wide each.

    Returns
    -------
    Building
        The floors ``F1``, ``F2``, ... with their spaces, doors and vertical links (the
        same seed gives the same building).

    Examples
    --------
    >>> b = generate_office_building(seed=1, floors=2, rooms_per_side=1)
    >>> b.name, [f.name for f in b.floors]
    ('OIL Sample Office', ['F1', 'F2'])
    """
    if floors < 1 or rooms_per_side < 1:
        raise ValueError("floors and rooms_per_side must be >= 1")
    if stairwells not in (1, 2):
        raise ValueError("stairwells must be 1 or 2")
    rng = np.random.default_rng(seed)
    d_south = float(rng.choice([5.0, 5.5, 6.0, 6.5, 7.0]))
    d_north = float(rng.choice([5.0, 5.5, 6.0, 6.5, 7.0]))
    y_c0 = d_south
    y_c1 = _snap(d_south + corridor_width)
    y_top = _snap(y_c1 + d_north)
    core = 8.5  # STAIR 3.5 + ELEV 2.5 + ELEC 2.5 (south); M LAV 3 + F LAV 3 + JAN/SHAFT 2.5
    row = _snap(rooms_per_side * float(rng.uniform(3.8, 5.2)))
    east = 3.5 if stairwells == 2 else 0.0  # second stairwell (south) and pantry (north)
    x_open = _snap(core + row + east)
    w_open = _snap(float(rng.uniform(8.0, 12.0)))
    x_mid, x_end = _snap(x_open + w_open / 2), _snap(x_open + w_open)
    y_split = _snap(0.5 * (y_c0 + y_c1))
    n_seg = max(1, int(np.ceil((x_open) / 16.0)))

    fp = _Footprint(y_c0, y_c1, y_top, core, row, x_open, x_mid, x_end, y_split, n_seg, east)
    built = [
        _build_floor(level, prefix, rng, fp, rooms_per_side, inner_door_prob)
        for level in range(floors)
    ]

    _vertical_portals(built, ["S1", "S2"][:stairwells])
    out = [_floor(fl, floor_height) for fl in built]
    meta = {
        "source": "oil.sim.building",
        "seed": str(seed),
        "floors": str(floors),
        "rooms_per_side": str(rooms_per_side),
        "stairwells": str(stairwells),
        "units": "m",
    }
    return Building(name=name, floors=tuple(out), metadata=meta)
