"""Hypothesis strategies: random *valid* buildings (clean for validate_and_repair).

Each floor is a row of axis-aligned rectangles standing on y = 0 (contours counter-clockwise
from the south-west corner, so edge 1 is the east wall and edge 3 the west wall), optionally
followed by point-only spaces. Neighbours are linked by a door (explicit pair) or an opening
(implicit pair) on their shared wall, positions consistent on both contours; the first space
of consecutive floors is linked by stair or elevator portals with opposite directions.
"""

from __future__ import annotations

from hypothesis import strategies as st
from shapely.geometry import Polygon

from oil.floorplan.categories import TABLE_7_1
from oil.floorplan.limits import MAX_ABS_ELEVATION, name_problem
from oil.floorplan.model import (
    Building,
    Direction,
    Floor,
    Portal,
    PortalKind,
    Space,
    SpaceCategory,
)

coord = st.floats(min_value=-1e5, max_value=1e5, allow_nan=False, allow_infinity=False)
length = st.floats(min_value=0.5, max_value=40.0, allow_nan=False, allow_infinity=False)
unit = st.floats(min_value=0.05, max_value=0.95, allow_nan=False)
text = st.text(
    st.characters(codec="utf-8", exclude_categories=("Cs", "Cc", "Cn", "Co")), max_size=8
)
#: Elevations and building names within oil.floorplan.limits (what an import accepts).
elevations = st.floats(-MAX_ABS_ELEVATION, MAX_ABS_ELEVATION, allow_nan=False)
building_names = text.filter(lambda n: name_problem(n, "building") is None)
type_codes = st.sampled_from(sorted(TABLE_7_1) + ["STOR", "WEIRD TYPE"])


@st.composite
def floors_of(draw: st.DrawFn, level: int, name: str, holes: bool) -> Floor:
    n = draw(st.integers(1, 5))
    widths = draw(st.lists(length, min_size=n, max_size=n))
    heights = draw(st.lists(length, min_size=n, max_size=n))
    x0 = draw(coord)
    spaces: list[Space] = []
    xs = [x0]
    for w in widths:
        xs.append(xs[-1] + w)
    for i in range(n):
        a, b, h = xs[i], xs[i + 1], heights[i]
        if not (b > a):  # float absorption at large offsets
            b = a + 1.0
            xs[i + 1] = b
        spaces.append(_rectangle(draw, f"{name}-{i}", a, b, h, holes))
    for k in range(draw(st.integers(0, 2))):
        spaces.append(
            Space(
                name=f"{name}-p{k}",
                type_code=draw(type_codes),
                category=draw(st.sampled_from(list(SpaceCategory))),
                centroid=(draw(coord), draw(coord)),
            )
        )
    portals: list[Portal] = []
    for i in range(n - 1):
        sa, sb = spaces[i], spaces[i + 1]
        ha, hb = heights[i], heights[i + 1]
        portals.extend(_wall_portals(draw, sa.name, sb.name, ha, hb))
    return Floor(
        name=name,
        level=level,
        elevation=draw(elevations),
        spaces=tuple(spaces),
        portals=tuple(portals),
    )


def _rectangle(draw: st.DrawFn, name: str, a: float, b: float, h: float, holes: bool) -> Space:
    """The space [a, b] x [0, h], with a 1 m square hole in its middle when drawn so."""
    ring = [(a, 0.0), (b, 0.0), (b, h), (a, h)]
    hole = []
    if holes and draw(st.booleans()) and b - a > 2 and h > 2:
        cx, cy = 0.5 * (a + b), 0.5 * h
        hole = [
            [
                (cx - 0.5, cy - 0.5),
                (cx - 0.5, cy + 0.5),
                (cx + 0.5, cy + 0.5),
                (cx + 0.5, cy - 0.5),
            ]
        ]
    poly = Polygon(ring, hole)
    c = poly.centroid
    return Space(
        name=name,
        type_code=draw(type_codes),
        category=draw(st.sampled_from(list(SpaceCategory))),
        centroid=(c.x, c.y),
        polygon=poly,
        triangles=((0, 1, 2), (0, 2, 3)) if draw(st.booleans()) else (),
    )


def _wall_portals(draw: st.DrawFn, a: str, b: str, ha: float, hb: float) -> list[Portal]:
    """A door, an opening or nothing on the wall between neighbours ``a`` (east wall, edge 1,
    height ``ha``) and ``b`` (west wall, edge 3, height ``hb``): both directions, positions
    consistent on both contours."""
    m = min(ha, hb)
    kind = draw(st.sampled_from(["door", "opening", "none"]))
    if kind == "door":
        y = draw(unit) * m
        return [
            Portal(a, b, PortalKind.EXPLICIT, edge_index=1, param=y / ha),
            Portal(b, a, PortalKind.EXPLICIT, edge_index=3, param=(hb - y) / hb),
        ]
    if kind == "opening":
        return [
            Portal(a, b, PortalKind.IMPLICIT, edge_index=1, min_param=0.0, max_param=m / ha),
            Portal(b, a, PortalKind.IMPLICIT, edge_index=3, min_param=(hb - m) / hb, max_param=1.0),
        ]
    return []


@st.composite
def buildings(draw: st.DrawFn, holes: bool = False) -> Building:
    """A random valid building; ``holes`` adds square holes to some rooms (GeoJSON only)."""
    n = draw(st.integers(1, 3))
    floors = [draw(floors_of(k, f"F{k}", holes)) for k in range(n)]
    for k in range(n - 1):
        kind = draw(st.sampled_from([PortalKind.STAIR, PortalKind.ELEVATOR, None]))
        if kind is None:
            continue
        lo, hi = floors[k].spaces[0].name, floors[k + 1].spaces[0].name
        floors[k] = Floor(
            floors[k].name,
            floors[k].level,
            floors[k].elevation,
            floors[k].spaces,
            floors[k].portals + (Portal(lo, hi, kind, Direction.UP),),
        )
        floors[k + 1] = Floor(
            floors[k + 1].name,
            floors[k + 1].level,
            floors[k + 1].elevation,
            floors[k + 1].spaces,
            floors[k + 1].portals + (Portal(hi, lo, kind, Direction.DOWN),),
        )
    meta = draw(st.dictionaries(text, text, max_size=3))
    return Building(name=draw(building_names), floors=tuple(floors), metadata=meta)


def by_source(b: Building) -> Building:
    """Portals of each floor grouped by source space (stable): the order thesis XML keeps."""
    floors = []
    for f in b.floors:
        order = {s.name: k for k, s in enumerate(f.spaces)}
        ps = tuple(sorted(f.portals, key=lambda p: order[p.source]))
        floors.append(Floor(f.name, f.level, f.elevation, f.spaces, ps))
    return Building(b.name, tuple(floors), b.metadata)
