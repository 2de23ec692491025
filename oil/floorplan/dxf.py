"""Legacy CAD floor plans (DXF) via ezdxf.

Layer convention (configurable with :class:`DxfLayerMap`; layer names match
case-insensitively, with shell wildcards):

* **rooms** (default ``ROOMS``, ``A-AREA``, ``A-ROOM``, ``SPACES``): closed LWPOLYLINE /
  POLYLINE outlines, one per space.
* **labels** (default ``ROOM-TEXT``, ``A-AREA-IDEN``, ``LABELS``; text on a rooms layer also
  counts): TEXT / MTEXT whose insertion point lies inside a room, or INSERTs with ATTRIBs
  (tags ``NAME``/``ROOM``/``NUMBER`` for the name, ``TYPE``/``USE``/``CODE`` for the type).
  Of plain texts inside a room, one that is a known type code (Table 7.1 or
  ``type_codes``) is the type and the other the name; a single text ``"32-300 OFF"`` is split
  when its last word(s) form a known type code. A room without a name is named
  ``{floor}-R{k}``; without a type it gets ``default_type`` (reported).
* **doors** (default ``DOORS``, ``A-DOOR``): LINE, LWPOLYLINE/POLYLINE, ARC (a door swing:
  the door centre is half-way between the hinge — the arc centre — and the swing end nearest
  the wall) or INSERT; and INSERTs of blocks named like ``door_blocks`` (default ``DOOR*``)
  on any layer. Each door becomes an explicit portal pair between the two rooms whose
  shared wall passes within ``door_tolerance`` of the door's centre; a door near no shared
  wall is reported (``door_unmatched``).
* **ignore** (default ``0``, ``DEFPOINTS``): not read, not reported. Entities on any other
  layer are counted and reported as ``unknown_layer`` warnings — never guessed at.

Open areas: two rooms of the Corridor or Common categories that share a wall of at least
``min_implicit`` metres get implicit portals along it (CAD subdivisions of open space are
virtual boundaries); set ``implicit_open=False`` to require doors everywhere.

Floors and vertical portals: one file per floor (:func:`load_dxf_floors`, floors ordered by
the level given with each file), or one file whose layers carry a floor prefix
``{floor}{floor_separator}`` (e.g. ``L1$ROOMS``, ``L2$DOORS`` with ``floor_separator="$"``;
DXF forbids ``:`` in layer names; floors ordered naturally by name, or by ``floor_order``).
Stairs (type ``STAIR``) and lifts (``ELEV``) on consecutive floors whose outlines overlap by
at least half the smaller area are joined by vertical portal pairs (UP/DOWN); a lift's
landings chain floor to floor, and the route builder lets one shaft serve every floor it
stops at.

Units: ``units`` when given (name or metres per unit), else the header's ``$INSUNITS``
(unitless → metres, reported).
"""

from __future__ import annotations

import fnmatch
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import shapely.ops
from shapely.geometry import Point, Polygon

from oil.floorplan.categories import TABLE_7_1, categorize, normalize_type_code
from oil.floorplan.errors import FloorPlanError
from oil.floorplan.model import (
    Building,
    Direction,
    Floor,
    Portal,
    PortalKind,
    Space,
    SpaceCategory,
)
from oil.floorplan.units import metres_per_unit
from oil.floorplan.validation import ImportResult, ValidationIssue, locate_on_contour

#: $INSUNITS codes → metres per unit (DXF reference).
INSUNITS = {
    1: 0.0254,
    2: 0.3048,
    3: 1609.344,
    4: 0.001,
    5: 0.01,
    6: 1.0,
    7: 1000.0,
    8: 2.54e-8,
    9: 2.54e-5,
    10: 0.9144,
    14: 0.1,
    15: 10.0,
}


@dataclass(frozen=True, slots=True)
class DxfLayerMap:
    """Which layers hold what (case-insensitive names or shell patterns).

    Parameters
    ----------
    rooms, labels, doors : tuple of str
        Layers of room outlines, of their name and type texts, of doors.
    door_blocks : tuple of str
        Block names of door INSERTs, on any layer.
    ignore : tuple of str
        Layers neither read nor reported.
    floor_separator : str, optional
        Layers named ``{floor}{floor_separator}{layer}`` belong to that floor.

    Examples
    --------
    >>> lm = DxfLayerMap(floor_separator="$")
    >>> lm.split("L2$A-DOOR"), lm.role("a-door"), lm.role("FURNITURE")
    (('L2', 'A-DOOR'), 'doors', None)
    """

    rooms: tuple[str, ...] = ("ROOMS", "A-AREA", "A-ROOM", "SPACES")
    labels: tuple[str, ...] = ("ROOM-TEXT", "A-AREA-IDEN", "LABELS")
    doors: tuple[str, ...] = ("DOORS", "A-DOOR")
    door_blocks: tuple[str, ...] = ("DOOR*",)
    ignore: tuple[str, ...] = ("0", "DEFPOINTS")
    floor_separator: str | None = None

    def role(self, layer: str) -> str | None:
        """``rooms``/``labels``/``doors``/``ignore`` for a layer name (floor prefix removed)."""
        name = layer.upper()
        for role in ("rooms", "labels", "doors", "ignore"):
            if any(fnmatch.fnmatchcase(name, p.upper()) for p in getattr(self, role)):
                return role
        return None

    def split(self, layer: str) -> tuple[str | None, str]:
        """(floor, base layer) under the floor-prefix convention."""
        if self.floor_separator and self.floor_separator in layer:
            f, base = layer.split(self.floor_separator, 1)
            return f, base
        return None, layer


@dataclass(frozen=True, slots=True)
class DxfOptions:
    """How DXF entities become spaces and portals.

    Parameters
    ----------
    door_tolerance : float, default 1.0
        Metres between a door's centre and the shared wall it opens.
    min_implicit : float, default 0.5
        Metres of shared wall for an implicit portal between open areas.
    implicit_open : bool, default True
        Join corridors and common areas that share a wall without a door.
    default_type : str, default "OTHER"
        The type code of a room without a type text.
    type_codes : tuple of str
        Type codes recognised in texts besides Table 7.1's.
    type_overrides : mapping of type code to category value, optional
    floor_height : float, default 3.5
        Metres between floors.

    Examples
    --------
    >>> res = load_dxf(example_dxf(), options=DxfOptions(default_type="LAB SP"))
    >>> sorted(s.type_code for s in res.building.spaces().values())
    ['OFF', 'OFF', 'STAIR']
    """

    door_tolerance: float = 1.0  # m between a door's centre and the shared wall
    min_implicit: float = 0.5  # m of shared wall for an implicit portal
    implicit_open: bool = True
    default_type: str = "OTHER"
    type_codes: tuple[str, ...] = ()  # extra codes recognised in texts
    type_overrides: Mapping[str, str] | None = None
    floor_height: float = 3.5


def _issue(
    sev: str, code: str, msg: str, space: str | None = None, field: str | None = None
) -> ValidationIssue:
    return ValidationIssue(sev, code, msg, space, field)  # type: ignore[arg-type]


def _read(source: str | Path | bytes) -> Any:
    from ezdxf import recover
    from ezdxf.filemanagement import read, readfile
    from ezdxf.lldxf.const import DXFError, DXFStructureError

    try:
        if isinstance(source, bytes):
            import io

            stream = io.StringIO(source.decode("utf-8", errors="replace"))
            return read(stream)
        try:
            return readfile(str(source))
        except DXFStructureError:
            doc, _ = recover.readfile(str(source))
            return doc
    except (OSError, DXFError, UnicodeDecodeError) as exc:
        raise FloorPlanError(f"cannot read DXF: {exc}", code="invalid-dxf", field="body") from None


def _scale(doc: Any, units: str | float | None, report: list[ValidationIssue]) -> float:
    if units is not None:
        return metres_per_unit(units)
    code = int(doc.header.get("$INSUNITS", 0) or 0)
    if code in INSUNITS:
        return INSUNITS[code]
    report.append(
        _issue(
            "warning",
            "units_assumed",
            f"$INSUNITS={code} (unitless/unknown): coordinates taken as metres",
            field="units",
        )
    )
    return 1.0


def _polyline_points(e: Any) -> tuple[np.ndarray, bool]:
    t = e.dxftype()
    if t == "LWPOLYLINE":
        pts = np.array([(p[0], p[1]) for p in e.get_points("xy")], float)
        return pts, bool(e.closed)
    if t == "POLYLINE":
        pts = np.array([(v.dxf.location.x, v.dxf.location.y) for v in e.vertices], float)
        return pts, bool(e.is_closed)
    return np.empty((0, 2)), False


def _texts(e: Any) -> list[tuple[str, np.ndarray, str | None]]:
    """(text, insertion point, attrib tag or None) items of a label entity."""
    t = e.dxftype()
    if t == "TEXT":
        return [(e.dxf.text, np.array([e.dxf.insert.x, e.dxf.insert.y]), None)]
    if t == "MTEXT":
        return [(e.plain_text(), np.array([e.dxf.insert.x, e.dxf.insert.y]), None)]
    if t == "INSERT":
        ins = np.array([e.dxf.insert.x, e.dxf.insert.y])
        return [(a.dxf.text, ins, a.dxf.tag.upper()) for a in e.attribs]
    return []


NAME_TAGS = ("NAME", "ROOM", "NUMBER", "ROOMNO", "ID")
TYPE_TAGS = ("TYPE", "USE", "CODE", "SPACETYPE")


def _name_type(
    items: list[tuple[str, str | None]], known: set[str]
) -> tuple[str | None, str | None]:
    name = typ = None
    for text, tag in items:
        if tag in NAME_TAGS and name is None:
            name = text.strip()
        elif tag in TYPE_TAGS and typ is None:
            typ = text.strip()
    plain = [t.strip() for t, tag in items if tag is None and t.strip()]
    for t in plain:
        if typ is None and normalize_type_code(t) in known:
            typ = t
        elif name is None:
            words = t.split()
            for k in range(min(2, len(words) - 1), 0, -1):  # "32-300 OFF", "R1 LAB SP"?
                tail = " ".join(words[-k:])
                if typ is None and normalize_type_code(tail) in known:
                    name, typ = " ".join(words[:-k]), tail
                    break
            else:
                name = t
    return name, typ


def _door_point(e: Any, scale: float) -> np.ndarray | None:
    """Reference point of a door entity (unscaled → metres); ARCs resolved later."""
    from ezdxf import bbox

    t = e.dxftype()
    if t == "LINE":
        return scale * np.array(
            [(e.dxf.start.x + e.dxf.end.x) / 2, (e.dxf.start.y + e.dxf.end.y) / 2]
        )
    if t in ("LWPOLYLINE", "POLYLINE"):
        pts, _ = _polyline_points(e)
        return scale * pts.mean(axis=0) if len(pts) else None
    if t == "INSERT":
        ext = bbox.extents(e.virtual_entities())
        if ext.has_data:
            c = ext.center
            return scale * np.array([c.x, c.y])
        return scale * np.array([e.dxf.insert.x, e.dxf.insert.y])
    return None


def _arc_door(e: Any, scale: float, walls: Any) -> np.ndarray:
    c = np.array([e.dxf.center.x, e.dxf.center.y]) * scale
    r = e.dxf.radius * scale
    ends = []
    for ang in (e.dxf.start_angle, e.dxf.end_angle):
        a = np.radians(ang)
        ends.append(c + r * np.array([np.cos(a), np.sin(a)]))
    if walls is None or walls.is_empty:
        return (c + ends[0]) / 2
    d = [walls.distance(Point(*p)) for p in ends]
    return (c + ends[int(np.argmin(d))]) / 2


def _natural(name: str) -> tuple[Any, ...]:
    return tuple(int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name))


@dataclass
class _FloorDraft:
    name: str
    rooms: list[tuple[Polygon, Any]]
    labels: list[tuple[str, np.ndarray, str | None]]
    doors: list[Any]


def _collect(
    doc: Any, layers: DxfLayerMap, report: list[ValidationIssue], single_floor: str
) -> dict[str, _FloorDraft]:
    drafts: dict[str, _FloorDraft] = {}
    unknown: dict[str, int] = {}
    msp = doc.modelspace()
    for e in msp:
        layer = e.dxf.layer
        floor, base = layers.split(layer)
        floor = floor or single_floor
        role = layers.role(base)
        d = drafts.setdefault(floor, _FloorDraft(floor, [], [], []))
        t = e.dxftype()
        if t == "INSERT" and any(
            fnmatch.fnmatchcase(e.dxf.name.upper(), p.upper()) for p in layers.door_blocks
        ):
            d.doors.append(e)
            continue
        if role == "ignore":
            continue
        if role == "rooms":
            if t in ("LWPOLYLINE", "POLYLINE"):
                d.rooms.append((None, e))  # type: ignore[arg-type]
            elif t in ("TEXT", "MTEXT", "INSERT"):
                d.labels.extend(_texts(e))
            continue
        if role == "labels":
            d.labels.extend(_texts(e))
            continue
        if role == "doors":
            d.doors.append(e)
            continue
        unknown[layer] = unknown.get(layer, 0) + 1
    for layer in sorted(unknown):
        report.append(
            _issue(
                "warning",
                "unknown_layer",
                f"layer {layer!r}: {unknown[layer]} entities not read (not in the layer map)",
                field="layers",
            )
        )
    return {k: v for k, v in drafts.items() if v.rooms or v.doors or v.labels}


def _room_polygon(
    e: Any, scale: float, floor_name: str, report: list[ValidationIssue]
) -> Polygon | None:
    """A rooms-layer polyline as a counter-clockwise simple polygon in metres (an invalid
    one repaired to its largest part), or None (open, degenerate or unusable; reported)."""
    pts, closed = _polyline_points(e)
    if not closed and len(pts) > 3 and np.allclose(pts[0], pts[-1]):
        closed = True
    if not closed:
        report.append(
            _issue(
                "warning",
                "open_polyline",
                f"floor {floor_name}: open polyline on a rooms layer skipped "
                f"(handle {e.dxf.handle})",
                field="rooms",
            )
        )
        return None
    pts = pts * scale
    if len(pts) > 1 and np.allclose(pts[0], pts[-1]):
        pts = pts[:-1]
    if len(pts) < 3:
        return None
    poly = Polygon(pts)
    if not poly.is_valid:
        fixed = shapely.make_valid(poly)
        parts = [g for g in getattr(fixed, "geoms", [fixed]) if g.geom_type == "Polygon"]
        if not parts:
            report.append(
                _issue(
                    "error",
                    "invalid_polygon",
                    f"floor {floor_name}: room polygon {e.dxf.handle} unusable",
                )
            )
            return None
        poly = max(parts, key=lambda g: g.area)
        report.append(
            _issue(
                "repaired",
                "invalid_polygon",
                f"floor {floor_name}: room polygon {e.dxf.handle} repaired",
            )
        )
    return shapely.geometry.polygon.orient(Polygon(poly.exterior), 1.0)


def _room_labels(
    d: _FloorDraft, arr: np.ndarray, scale: float, report: list[ValidationIssue]
) -> list[list[tuple[str, str | None]]]:
    """The label texts inside each room (the smallest containing room wins, for nested
    outlines); labels inside no room are reported."""
    items: list[list[tuple[str, str | None]]] = [[] for _ in range(len(arr))]
    pts = np.array([p for _, p, _ in d.labels], float).reshape(-1, 2) * scale
    if not (len(arr) and len(pts)):
        return items
    tree = shapely.STRtree(arr)
    pi, ri = tree.query(shapely.points(pts), predicate="within")
    area = shapely.area(arr)
    best: dict[int, int] = {}
    for p, r in zip(pi.tolist(), ri.tolist(), strict=True):
        if p not in best or area[r] < area[best[p]]:
            best[p] = r
    for p, r in sorted(best.items()):
        items[r].append((d.labels[p][0], d.labels[p][2]))
    for p in sorted(set(range(len(pts))) - set(best)):
        report.append(
            _issue(
                "warning",
                "label_outside_rooms",
                f"floor {d.name}: text {d.labels[p][0]!r} inside no room",
                field="labels",
            )
        )
    return items


def _unique_name(name: str, used_names: set[str], report: list[ValidationIssue]) -> str:
    """``name``, or ``name#2``, ``name#3``, ... when taken (reported); marked as used."""
    base, j = name, 2
    while name in used_names:
        name = f"{base}#{j}"
        j += 1
    if name != base:
        report.append(
            _issue(
                "repaired",
                "duplicate_name",
                f"room name {base!r} repeated: renamed {name!r}",
                space=name,
            )
        )
    used_names.add(name)
    return name


def _room_space(
    poly: Polygon,
    name: str,
    typ: str | None,
    opt: DxfOptions,
    report: list[ValidationIssue],
) -> Space:
    """The space of one room: its type (the default type when no text gave one, reported),
    Table 7.1 category and a centroid inside it."""
    if not typ:
        typ = opt.default_type
        report.append(
            _issue(
                "warning",
                "space_without_type",
                f"no type text inside room {name!r}: {typ!r} used",
                space=name,
            )
        )
    cat = categorize(typ, opt.type_overrides)
    c = poly.centroid if poly.contains(poly.centroid) else poly.representative_point()
    return Space(name, normalize_type_code(typ), cat, (float(c.x), float(c.y)), poly)


def _door_portals(
    d: _FloorDraft,
    spaces: list[Space],
    arr: np.ndarray,
    scale: float,
    opt: DxfOptions,
    report: list[ValidationIssue],
) -> list[Portal]:
    """Explicit portal pairs where a door lies on the wall shared by two rooms, and (with
    ``implicit_open``) implicit portals along long shared walls."""
    portals: list[Portal] = []
    walls = shapely.union_all([s.polygon.exterior for s in spaces if s.polygon is not None])
    tree = shapely.STRtree(arr)
    for e in d.doors:
        pt = _arc_door(e, scale, walls) if e.dxftype() == "ARC" else _door_point(e, scale)
        if pt is None:
            continue
        pair = _door_pair(pt, arr, tree, opt.door_tolerance)
        if pair is None:
            report.append(
                _issue(
                    "warning",
                    "door_unmatched",
                    f"floor {d.name}: door at ({pt[0]:.2f}, {pt[1]:.2f}) is "
                    "near no wall shared by two rooms",
                    field="doors",
                )
            )
            continue
        a, b, q = pair
        for s, t in ((a, b), (b, a)):
            ei, par, _ = locate_on_contour(spaces[s].contour, q)
            portals.append(
                Portal(
                    spaces[s].name, spaces[t].name, PortalKind.EXPLICIT, edge_index=ei, param=par
                )
            )
    if opt.implicit_open:
        portals.extend(_implicit(spaces, arr, tree, opt.min_implicit))
    return portals


def _build_floor(
    d: _FloorDraft,
    level: int,
    scale: float,
    opt: DxfOptions,
    report: list[ValidationIssue],
    used_names: set[str],
) -> Floor:
    known = (
        set(TABLE_7_1)
        | {normalize_type_code(c) for c in opt.type_codes}
        | {normalize_type_code(c) for c in (opt.type_overrides or {})}
    )
    polys = [p for _, e in d.rooms if (p := _room_polygon(e, scale, d.name, report)) is not None]
    arr = np.array(polys, dtype=object)
    items = _room_labels(d, arr, scale, report)
    spaces: list[Space] = []
    for k, (poly, its) in enumerate(zip(polys, items, strict=True)):
        name, typ = _name_type(its, known)
        name = _unique_name(name or f"{d.name}-R{k + 1}", used_names, report)
        spaces.append(_room_space(poly, name, typ, opt, report))
    portals = _door_portals(d, spaces, arr, scale, opt, report) if spaces else []
    return Floor(d.name, level, level * opt.floor_height, tuple(spaces), tuple(portals))


def _door_pair(
    pt: np.ndarray, arr: np.ndarray, tree: Any, tol: float
) -> tuple[int, int, np.ndarray] | None:
    """The two rooms whose shared wall is nearest ``pt`` (within ``tol``) and the door point
    projected onto that wall."""
    p = Point(*pt)
    cand = sorted(tree.query(p.buffer(tol), predicate="intersects").tolist())
    best = None
    for i in range(len(cand)):
        for j in range(i + 1, len(cand)):
            a, b = cand[i], cand[j]
            shared = arr[a].exterior.intersection(arr[b].buffer(0.05))
            if shared.is_empty or shared.length < 0.1:
                continue
            dist = shared.distance(p)
            if dist <= tol and (best is None or dist < best[0]):
                q = shapely.ops.nearest_points(shared, p)[0]
                best = (dist, a, b, np.array([q.x, q.y]))
    if best is None:
        return None
    return best[1], best[2], best[3]


def _implicit(spaces: Sequence[Space], arr: np.ndarray, tree: Any, min_len: float) -> list[Portal]:
    open_cat = (SpaceCategory.CORRIDOR, SpaceCategory.COMMON)
    out: list[Portal] = []
    ai, bi = tree.query(shapely.buffer(arr, 0.05), predicate="intersects")
    for a, b in sorted(
        {(int(min(x, y)), int(max(x, y))) for x, y in zip(ai, bi, strict=True) if x != y}
    ):
        if spaces[a].category not in open_cat or spaces[b].category not in open_cat:
            continue
        for s, t in ((a, b), (b, a)):
            c = spaces[s].contour
            nb = arr[t].buffer(0.05)
            for ei in range(len(c)):
                seg = shapely.LineString([c[ei], c[(ei + 1) % len(c)]])
                part = seg.intersection(nb)
                if part.is_empty or part.length < min_len:
                    continue
                coords = shapely.get_coordinates(part)
                L = seg.length
                ts = [seg.project(Point(*q)) / L for q in coords]
                out.append(
                    Portal(
                        spaces[s].name,
                        spaces[t].name,
                        PortalKind.IMPLICIT,
                        edge_index=ei,
                        min_param=float(min(ts)),
                        max_param=float(max(ts)),
                    )
                )
    return out


def _vertical(floors: list[Floor]) -> list[Floor]:
    """Vertical portal pairs between overlapping STAIR/ELEV spaces of consecutive floors."""
    extra: list[list[Portal]] = [[] for _ in floors]
    kinds = {"STAIR": PortalKind.STAIR, "ELEV": PortalKind.ELEVATOR}
    for i in range(len(floors) - 1):
        lo, hi = floors[i], floors[i + 1]
        for code, kind in kinds.items():
            a = [(s, p) for s in lo.spaces if s.type_code == code and (p := s.polygon) is not None]
            b = [(t, p) for t in hi.spaces if t.type_code == code and (p := t.polygon) is not None]
            for s, sp in a:
                for t, tp in b:
                    ov = sp.intersection(tp).area
                    if ov >= 0.5 * min(sp.area, tp.area):
                        extra[i].append(Portal(s.name, t.name, kind, Direction.UP))
                        extra[i + 1].append(Portal(t.name, s.name, kind, Direction.DOWN))
    return [
        Floor(f.name, f.level, f.elevation, f.spaces, f.portals + tuple(x))
        for f, x in zip(floors, extra, strict=True)
    ]


def load_dxf(
    source: str | Path | bytes,
    *,
    layers: DxfLayerMap | None = None,
    units: str | float | None = None,
    floor_name: str = "F1",
    level: int = 0,
    building_name: str | None = None,
    floor_order: Sequence[str] | None = None,
    options: DxfOptions | None = None,
) -> ImportResult:
    """A DXF floor plan: one floor, or several under the layer floor-prefix convention.

    Parameters
    ----------
    source : str, Path or bytes
        A file name, or the document.
    layers : DxfLayerMap, optional
    units : str or float, optional
        Without it, the header's ``$INSUNITS``.
    floor_name, level : str and int, default "F1" and 0
        The floor of a file without floor prefixes.
    building_name : str, optional
        Defaults to the file's stem.
    floor_order : sequence of str, optional
        The order of prefixed floors (natural order by name otherwise).
    options : DxfOptions, optional

    Returns
    -------
    ImportResult
        Not validated yet: :func:`oil.floorplan.io.load_floorplan` does it.

    Examples
    --------
    >>> res = load_dxf(example_dxf(), units="m")
    >>> doors = {(p.source, p.target) for p in res.building.portals()}
    >>> sorted(res.building.spaces()), sorted(doors)
    (['101', '102', '1S'], [('101', '102'), ('102', '101')])
    """
    lm = layers or DxfLayerMap()
    opt = options or DxfOptions()
    report: list[ValidationIssue] = []
    doc = _read(source)
    scale = _scale(doc, units, report)
    drafts = _collect(doc, lm, report, floor_name)
    if not drafts or not any(d.rooms for d in drafts.values()):
        raise FloorPlanError(
            f"no closed room polylines on layers {list(lm.rooms)}", code="no-spaces", field="layers"
        )
    names = list(drafts)
    if floor_order:
        missing = [n for n in names if n not in floor_order]
        names = [n for n in floor_order if n in drafts] + sorted(missing, key=_natural)
    else:
        names = sorted(names, key=_natural)
    used: set[str] = set()
    multi = len(names) > 1
    floors = [
        _build_floor(drafts[n], (i if multi else level), scale, opt, report, used)
        for i, n in enumerate(names)
    ]
    floors = _vertical(floors)
    name = building_name or (Path(source).stem if isinstance(source, (str, Path)) else "dxf")
    meta = {"format": "dxf", "metres_per_unit": repr(scale)}
    return ImportResult(Building(name, tuple(floors), meta), tuple(report))


def load_dxf_floors(
    files: Iterable[tuple[str | Path | bytes, str, int]],
    *,
    layers: DxfLayerMap | None = None,
    units: str | float | None = None,
    building_name: str = "dxf",
    options: DxfOptions | None = None,
) -> ImportResult:
    """One DXF file per floor; vertical portals between overlapping stairs/lifts of
    consecutive floors.

    Parameters
    ----------
    files : iterable of (source, floor name, level)
        Ordered by level.
    layers : DxfLayerMap, optional
    units : str or float, optional
    building_name : str, default "dxf"
    options : DxfOptions, optional

    Returns
    -------
    ImportResult

    Examples
    --------
    >>> res = load_dxf_floors([(example_dxf(1), "F1", 0), (example_dxf(2), "F2", 1)], units="m")
    >>> [f.name for f in res.building.floors]
    ['F1', 'F2']
    >>> [(p.source, p.target, p.direction.value) for p in res.building.portals() if p.is_vertical]
    [('1S', '2S', 'up'), ('2S', '1S', 'down')]
    """
    floors: list[Floor] = []
    report: list[ValidationIssue] = []
    used: set[str] = set()
    lm = layers or DxfLayerMap()
    opt = options or DxfOptions()
    for src, fname, lvl in sorted(files, key=lambda t: t[2]):
        doc = _read(src)
        scale = _scale(doc, units, report)
        drafts = _collect(
            doc,
            DxfLayerMap(lm.rooms, lm.labels, lm.doors, lm.door_blocks, lm.ignore, None),
            report,
            fname,
        )
        if fname not in drafts:
            raise FloorPlanError(
                f"floor {fname}: no room polylines", code="no-spaces", field="layers"
            )
        floors.append(_build_floor(drafts[fname], lvl, scale, opt, report, used))
    floors = _vertical(floors)
    return ImportResult(Building(building_name, tuple(floors), {"format": "dxf"}), tuple(report))


def example_dxf(floor: int = 1) -> bytes:
    """A toy DXF floor for examples and tests: two 4 x 3 m offices ``{floor}01`` and
    ``{floor}02`` with a door between them, and a stairwell ``{floor}S`` north of them.

    Parameters
    ----------
    floor : int, default 1
        Prefixes the room names, so that floors of one building have distinct names.

    Returns
    -------
    bytes
        An ASCII DXF document (metres; layers ``ROOMS``, ``ROOM-TEXT``, ``DOORS``).

    Examples
    --------
    >>> from oil.floorplan.io import detect_format
    >>> detect_format(example_dxf())
    'dxf'
    """
    import io

    from ezdxf.filemanagement import new

    doc = new()
    msp = doc.modelspace()
    rooms = [(f"{floor}01 OFF", (0, 0, 4, 3)), (f"{floor}02 OFF", (4, 0, 8, 3))]
    rooms.append((f"{floor}S STAIR", (0, 3, 3, 6)))
    for label, (x0, y0, x1, y1) in rooms:
        outline = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        msp.add_lwpolyline(outline, close=True, dxfattribs={"layer": "ROOMS"})
        msp.add_text(label, dxfattribs={"layer": "ROOM-TEXT", "insert": (x0 + 0.5, y0 + 1)})
    msp.add_line((4, 1), (4, 2), dxfattribs={"layer": "DOORS"})
    out = io.StringIO()
    doc.write(out)
    return out.getvalue().encode()
