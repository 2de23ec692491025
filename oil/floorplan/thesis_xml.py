"""The MIT floor-plan XML of the thesis (§7.1, Figure 7-1): reader and writer.

Tree: ``corpus → building → floor → space`` (documents rooted at ``building``, ``floor`` or a
single ``space`` are accepted too). What is read (tags and attributes are case-insensitive):

* ``<building name>``; a corpus with several buildings needs ``building_name`` to pick one.
* ``<floor name level elevation>``: ``level`` (int) defaults to the floor's document order,
  ``elevation`` (in the document's units) to ``level * floor_height`` metres. Floors are
  sorted by level.
* ``<space type name [category]>``: ``category`` is an OIL extension (a
  :class:`~oil.floorplan.model.SpaceCategory` value) written by :func:`dump_thesis_xml`;
  the category is ``type_overrides`` first, then ``category``, then Table 7.1.
* ``<contour>`` with ``<centroid x y>`` (recomputed if absent), ``<extent>`` (ignored: derived)
  and ``<point x y>`` items; a closing point repeating the first is the format's convention and
  is dropped silently (triangle indices pointing at it are mapped to point 0). A space with no
  points keeps only its centroid (``polygon=None``).
* ``<portal type class target [direction]>``: type ``explicit``/``door``, ``implicit``,
  ``stair``, ``elevator``/``elev``/``lift``; ``class`` is checked against the type;
  ``direction`` ``UP``/``DOWN``. ``<edge index param>`` (explicit) or
  ``<edge index minparam maxparam>`` (implicit).
* ``<triangle v0 v1 v2>`` indices into the contour points.

Coordinates are multiplied by the metres-per-unit of ``units`` ("ft" for the thesis corpus).
Parsing uses defusedxml only, with DTDs, entities and external references forbidden: such
documents raise :class:`FloorPlanError` code ``unsafe-xml``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET  # writing only; parsing goes through defusedxml
from collections.abc import Mapping
from typing import Any, Literal, overload

import defusedxml
import defusedxml.ElementTree as DET
import numpy as np
import shapely
from shapely.geometry import Polygon

from oil.floorplan.categories import categorize, normalize_type_code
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
from oil.floorplan.validation import (
    ImportResult,
    RepairOptions,
    ValidationIssue,
    validate_and_repair,
)

PORTAL_TYPES: Mapping[str, PortalKind] = {
    "explicit": PortalKind.EXPLICIT,
    "door": PortalKind.EXPLICIT,
    "implicit": PortalKind.IMPLICIT,
    "stair": PortalKind.STAIR,
    "stairs": PortalKind.STAIR,
    "elevator": PortalKind.ELEVATOR,
    "elev": PortalKind.ELEVATOR,
    "lift": PortalKind.ELEVATOR,
}

DEFAULT_FLOOR_HEIGHT = 3.5  # metres, when a floor has no elevation attribute
EXTENT_TOLERANCE = 1e-3  # metres between <extent> and the points' bounding box


def _tag(el: Any) -> str:
    t = el.tag if isinstance(el.tag, str) else ""
    return t.rsplit("}", 1)[-1].lower()


def _attrs(el: Any) -> dict[str, str]:
    return {k.rsplit("}", 1)[-1].lower(): v for k, v in el.attrib.items()}


def _children(el: Any, tag: str) -> list[Any]:
    return [c for c in el if _tag(c) == tag]


@overload
def _num(
    attrs: Mapping[str, str],
    key: str,
    *,
    space: str | None,
    field: str,
    required: Literal[True] = ...,
) -> float: ...
@overload
def _num(
    attrs: Mapping[str, str], key: str, *, space: str | None, field: str, required: bool
) -> float | None: ...
def _num(
    attrs: Mapping[str, str], key: str, *, space: str | None, field: str, required: bool = True
) -> float | None:
    raw = attrs.get(key)
    if raw is None:
        if required:
            raise FloorPlanError(
                f"missing attribute {key!r} at {field}",
                code="missing-attribute",
                space=space,
                field=f"{field}.{key}",
            )
        return None
    try:
        v = float(raw)
    except ValueError:
        raise FloorPlanError(
            f"{field}.{key}: {raw!r} is not a number",
            code="invalid-number",
            space=space,
            field=f"{field}.{key}",
        ) from None
    return v


@overload
def _int(
    attrs: Mapping[str, str],
    key: str,
    *,
    space: str | None,
    field: str,
    required: Literal[True] = ...,
) -> int: ...
@overload
def _int(
    attrs: Mapping[str, str], key: str, *, space: str | None, field: str, required: bool
) -> int | None: ...
def _int(
    attrs: Mapping[str, str], key: str, *, space: str | None, field: str, required: bool = True
) -> int | None:
    v = _num(attrs, key, space=space, field=field, required=required)
    if v is None:
        return None
    if not math.isfinite(v) or v != int(v):
        raise FloorPlanError(
            f"{field}.{key}: {attrs[key]!r} is not an integer",
            code="invalid-number",
            space=space,
            field=f"{field}.{key}",
        )
    return int(v)


def parse_xml(data: bytes | str) -> Any:
    """Parse with defusedxml, DTDs/entities/external references forbidden.

    Parameters
    ----------
    data : bytes or str
        An XML document.

    Returns
    -------
    xml.etree.ElementTree.Element
        Its root element.

    Raises
    ------
    FloorPlanError
        ``unsafe-xml`` (a DTD, an entity or an external reference) or ``invalid-xml``.

    Examples
    --------
    >>> parse_xml(b"<corpus name='c'/>").attrib
    {'name': 'c'}
    >>> parse_xml(b"<!DOCTYPE x [<!ENTITY e 'boom'>]><x>&e;</x>")
    Traceback (most recent call last):
    ...
    oil.floorplan.errors.FloorPlanError: unsafe XML rejected: DTDForbidden
    """
    try:
        return DET.fromstring(data, forbid_dtd=True, forbid_entities=True, forbid_external=True)
    except defusedxml.DefusedXmlException as exc:
        raise FloorPlanError(
            f"unsafe XML rejected: {type(exc).__name__}", code="unsafe-xml", field="body"
        ) from None
    except (ET.ParseError, ValueError, LookupError) as exc:  # LookupError: unknown encoding
        raise FloorPlanError(f"malformed XML: {exc}", code="invalid-xml", field="body") from None


class _Reader:
    def __init__(
        self, scale: float, overrides: Mapping[str, str] | None, floor_height: float
    ) -> None:
        self.scale = scale
        self.overrides = overrides
        self.floor_height = floor_height
        self.report: list[ValidationIssue] = []

    def warn(
        self, severity: str, code: str, msg: str, space: str | None, field: str | None
    ) -> None:
        self.report.append(ValidationIssue(severity, code, msg, space, field))  # type: ignore[arg-type]

    def building(self, el: Any, name: str | None) -> Building:
        floors_el = _children(el, "floor") or [e for e in el.iter() if _tag(e) == "floor"]
        if not floors_el and any(_tag(e) == "space" for e in el.iter()):
            floors_el = [el]
        floors = [self.floor(f, i) for i, f in enumerate(floors_el)]
        floors.sort(key=lambda f: f.level)
        return Building(name or "building", tuple(floors))

    def floor(self, el: Any, order: int) -> Floor:
        a = _attrs(el)
        name = a.get("name") or str(order)
        fld = f"floor[{name}]"
        try:
            level = _int(a, "level", space=None, field=fld, required=False)
        except FloorPlanError:
            level = None
            self.warn(
                "warning",
                "invalid-level",
                f"{fld}: level {a['level']!r} is not an integer; document order {order} used",
                None,
                f"{fld}.level",
            )
        level = order if level is None else level
        try:
            elev = _num(a, "elevation", space=None, field=fld, required=False)
        except FloorPlanError:
            elev = math.nan
        if elev is not None and not math.isfinite(elev):
            self.warn(
                "warning",
                "invalid-elevation",
                f"{fld}: elevation {a['elevation']!r} unusable; level x {self.floor_height} m used",
                None,
                f"{fld}.elevation",
            )
            elev = None
        elevation = level * self.floor_height if elev is None else elev * self.scale
        spaces, portals = [], []
        for sp in el.iter():
            if _tag(sp) == "space":
                s, ps = self.space(sp)
                spaces.append(s)
                portals.extend(ps)
        return Floor(name, level, float(elevation), tuple(spaces), tuple(portals))

    def space(self, el: Any) -> tuple[Space, list[Portal]]:
        a = _attrs(el)
        name = a.get("name")
        if not name:
            raise FloorPlanError(
                "space without a name attribute", code="missing-attribute", field="space.name"
            )
        type_code = a.get("type", "")
        category = self.category(a, name, type_code)
        centroid, arr = self.contour(el, name)
        n_raw = len(arr)
        closing = n_raw > 1 and bool(np.all(arr[-1] == arr[0]))
        if closing:
            arr = arr[:-1]
        polygon = None
        if len(arr) >= 3:
            polygon = Polygon(arr)
        elif len(arr):
            raise FloorPlanError(
                f"space {name!r}: contour has {len(arr)} point(s), need 3",
                code="degenerate-polygon",
                space=name,
                field="contour",
            )
        tris: list[tuple[int, int, int]] = []
        for i, te in enumerate(_children(el, "triangle")):
            ta = _attrs(te)
            f = f"triangle[{i}]"
            v = [_int(ta, k, space=name, field=f) for k in ("v0", "v1", "v2")]
            if closing:  # the repeated closing point is dropped: its index is point 0's
                v = [0 if x == n_raw - 1 else x for x in v]
            tris.append((v[0], v[1], v[2]))
        portals = [
            p
            for i, pe in enumerate(_children(el, "portal"))
            if (p := self.portal(pe, name, i)) is not None
        ]
        space = Space(
            name=name,
            type_code=type_code,
            category=category,
            centroid=(float(centroid[0]), float(centroid[1])),
            polygon=polygon,
            triangles=tuple(tris),
        )
        return space, portals

    def category(self, a: dict[str, str], name: str, type_code: str) -> SpaceCategory:
        """Table 7.1's category of ``type_code`` (the overrides first), else the file's
        ``category`` attribute when it names one."""
        if not type_code:
            self.warn(
                "warning",
                "missing-type",
                "space without a type; category Other",
                name,
                "space.type",
            )
        overridden = bool(self.overrides) and normalize_type_code(type_code) in {
            normalize_type_code(k) for k in self.overrides or {}
        }
        category = categorize(type_code, self.overrides)
        if "category" in a and not overridden:
            try:
                category = SpaceCategory(a["category"].strip().lower())
            except ValueError:
                self.warn(
                    "warning",
                    "invalid-category",
                    f"unknown category {a['category']!r} ignored",
                    name,
                    "space.category",
                )
        return category

    def contour(self, el: Any, name: str) -> tuple[tuple[float, float], np.ndarray]:
        """The first ``<contour>``'s centroid (NaN when absent) and points, in metres; its
        ``<extent>`` only checked against the points."""
        s = self.scale
        centroid = (math.nan, math.nan)
        pts: list[tuple[float, float]] = []
        extent: list[float | None] = [None]
        contours = _children(el, "contour")
        if len(contours) > 1:
            self.warn(
                "warning", "several-contours", "only the first <contour> is used", name, "contour"
            )
        if contours:
            c = contours[0]
            for ce in _children(c, "centroid")[:1]:
                ca = _attrs(ce)
                centroid = (
                    _num(ca, "x", space=name, field="contour.centroid") * s,
                    _num(ca, "y", space=name, field="contour.centroid") * s,
                )
            for i, pe in enumerate(_children(c, "point")):
                pa = _attrs(pe)
                f = f"contour.point[{i}]"
                pts.append(
                    (_num(pa, "x", space=name, field=f) * s, _num(pa, "y", space=name, field=f) * s)
                )
            for ee in _children(c, "extent")[:1]:
                ea = _attrs(ee)
                extent = [
                    _num(ea, k, space=name, field="contour.extent", required=False)
                    for k in ("minx", "miny", "maxx", "maxy")
                ]
        arr = np.asarray(pts, dtype=float).reshape(-1, 2)
        self.check_extent(arr, extent, name)
        if not np.isfinite(arr).all() or not all(
            math.isfinite(v) or math.isnan(v) for v in centroid
        ):
            raise FloorPlanError(
                f"space {name!r}: non-finite coordinate",
                space=name,
                code="invalid-coordinate",
                field="contour",
            )
        return centroid, arr

    def check_extent(self, arr: np.ndarray, extent: list[float | None], name: str) -> None:
        """Warn when the file's ``<extent>`` is off the points' bounding box."""
        if not len(arr) or any(v is None for v in extent):
            return
        box = np.concatenate([arr.min(axis=0), arr.max(axis=0)])
        off = float(np.max(np.abs(box - np.asarray(extent, dtype=float) * self.scale)))
        if not off <= EXTENT_TOLERANCE:
            self.warn(
                "warning",
                "extent-mismatch",
                f"<extent> differs from the points' bounding box by {off:.3g} m "
                "(ignored: derived from the points)",
                name,
                "contour.extent",
            )

    def portal(self, el: Any, source: str, i: int) -> Portal | None:
        a = _attrs(el)
        fld = f"portal[{i}]"
        target = a.get("target")
        if not target:
            self.warn(
                "error", "missing-target", f"{fld} without target; dropped", source, f"{fld}.target"
            )
            return None
        kind = PORTAL_TYPES.get(a.get("type", "").strip().lower())
        if kind is None:
            self.warn(
                "error",
                "unknown-portal-type",
                f"{fld} -> {target}: unknown type {a.get('type')!r}; dropped",
                source,
                f"{fld}.type",
            )
            return None
        cls = a.get("class", "").strip().lower()
        if cls and cls != kind.portal_class.value:
            self.warn(
                "warning",
                "portal-class-mismatch",
                f"{fld} -> {target}: class {cls!r} disagrees with type {kind.value!r}; type kept",
                source,
                f"{fld}.class",
            )
        direction = None
        if a.get("direction"):
            try:
                direction = Direction(a["direction"].strip().lower())
            except ValueError:
                self.warn(
                    "warning",
                    "invalid-direction",
                    f"{fld} -> {target}: direction {a['direction']!r} ignored",
                    source,
                    f"{fld}.direction",
                )
        edge_index = param = lo = hi = None
        edges = _children(el, "edge")
        if len(edges) > 1:
            self.warn(
                "warning",
                "several-edges",
                f"{fld} -> {target}: only the first <edge> is used",
                source,
                f"{fld}.edge",
            )
        if edges:
            ea = _attrs(edges[0])
            f = f"{fld}.edge"
            edge_index = _int(ea, "index", space=source, field=f)
            param = _num(ea, "param", space=source, field=f, required=False)
            lo = _num(ea, "minparam", space=source, field=f, required=False)
            hi = _num(ea, "maxparam", space=source, field=f, required=False)
        return Portal(source, target, kind, direction, edge_index, param, lo, hi)


def _pick_building(root: Any, building_name: str | None) -> tuple[Any, str | None]:
    tag = _tag(root)
    if tag == "building":
        return root, _attrs(root).get("name")
    if tag in ("floor", "space"):
        return root, None
    if tag != "corpus":
        raise FloorPlanError(
            f"unexpected root element <{root.tag}>; expected corpus, building, floor or space",
            code="unexpected-root",
            field="body",
        )
    buildings = [b for b in root.iter() if _tag(b) == "building"]
    if not buildings:
        if any(_tag(e) == "floor" for e in root):
            return root, _attrs(root).get("name")
        raise FloorPlanError("corpus holds no building", code="missing-geometry", field="body")
    if len(buildings) == 1:
        return buildings[0], _attrs(buildings[0]).get("name")
    names = [_attrs(b).get("name") for b in buildings]
    if building_name in names:
        return buildings[names.index(building_name)], building_name
    raise FloorPlanError(
        f"corpus holds {len(buildings)} buildings {names}; name one with building_name",
        code="ambiguous-building",
        field="building",
    )


def load_thesis_xml(
    data: bytes | str,
    *,
    units: str | float = "m",
    type_overrides: Mapping[str, str] | None = None,
    building_name: str | None = None,
    floor_height: float = DEFAULT_FLOOR_HEIGHT,
    origin: str | tuple[float, float] = "keep",
    validate: bool = True,
    repair_options: RepairOptions | None = None,
) -> ImportResult:
    """Parse a thesis floor-plan XML document (Figure 7-1) into a validated Building (metres).

    Parameters
    ----------
    data : bytes or str
    units : str or float, default "m"
        The document's units ("ft" for the thesis corpus), or metres per unit.
    type_overrides : mapping of type code to category value, optional
    building_name : str, optional
        Picks a building of a multi-building corpus and names the result.
    floor_height : float
        Metres between floors, for floors without an elevation.
    origin : "keep", "min" or (x, y), default "keep"
        ``"keep"`` the document's frame; ``"min"`` moves the lower-left corner of all
        contours to (0, 0); an (x, y) in document units becomes (0, 0). The shift, in
        metres, is kept in ``metadata["origin_x"/"origin_y"]``.
    validate : bool, default True
        Run :func:`~oil.floorplan.validation.validate_and_repair`, tuned by
        ``repair_options``.
    repair_options : RepairOptions, optional

    Returns
    -------
    ImportResult

    Examples
    --------
    >>> xml = dump_thesis_xml(Building.example(), units="ft")
    >>> b = load_thesis_xml(xml, units="ft").building
    >>> b.name, sorted(b.spaces()), round(b.spaces()["R1"].polygon.area, 6)
    ('example', ['C', 'R1', 'R2', 'X'], 40.0)
    """
    scale = metres_per_unit(units)
    _check_overrides(type_overrides)
    root = parse_xml(data)
    el, xml_name = _pick_building(root, building_name)
    reader = _Reader(scale, type_overrides, floor_height)
    if _tag(el) == "space":
        s, ps = reader.space(el)
        b = Building("building", (Floor("0", 0, 0.0, (s,), tuple(ps)),))
    elif _tag(el) == "floor":
        b = Building("building", (reader.floor(el, 0),))
    else:
        b = reader.building(el, xml_name)
    name = building_name or xml_name or b.name
    meta = {
        "format": "thesis-xml",
        "metres_per_unit": repr(scale),
        **({"source_name": xml_name} if xml_name else {}),
    }
    b = Building(name, b.floors, meta)
    if origin != "keep":
        b = _move_origin(b, origin, scale)
    if not validate:
        return ImportResult(b, tuple(reader.report))
    res = validate_and_repair(b, options=repair_options)
    return ImportResult(res.building, tuple(reader.report) + res.report)


def _move_origin(b: Building, origin: str | tuple[float, float], scale: float) -> Building:
    """``b`` moved so that ``origin`` ("min" or (x, y) in document units) is (0, 0); the
    shift, in metres, recorded in the metadata."""
    if origin == "min":
        pts = [
            s.contour if s.polygon is not None else np.asarray([s.centroid])
            for f in b.floors
            for s in f.spaces
        ]
        allp = np.vstack(pts) if pts else np.zeros((1, 2))
        dx, dy = (float(v) for v in allp.min(axis=0))
    elif isinstance(origin, tuple) and len(origin) == 2:
        dx, dy = float(origin[0]) * scale, float(origin[1]) * scale
    else:
        raise FloorPlanError(
            f"origin must be 'keep', 'min' or (x, y), got {origin!r}",
            code="invalid-value",
            field="origin",
        )
    moved = translate_building(b, -dx, -dy)
    return Building(
        moved.name, moved.floors, {**b.metadata, "origin_x": repr(dx), "origin_y": repr(dy)}
    )


def translate_building(b: Building, dx: float, dy: float) -> Building:
    """The building moved by (dx, dy) metres (polygons and centroids; portals are relative).

    Parameters
    ----------
    b : Building
    dx, dy : float
        The shift, in metres.

    Returns
    -------
    Building

    Examples
    --------
    >>> moved = translate_building(Building.example(), 100.0, -5.0)
    >>> moved.spaces()["R1"].centroid, moved.spaces()["R1"].contour[0].tolist()
    ((104.0, -2.5), [100.0, -5.0])
    """

    def move(s: Space) -> Space:
        poly = (
            None
            if s.polygon is None
            else shapely.transform(s.polygon, lambda xy: xy + np.array([dx, dy]))
        )
        return Space(
            s.name,
            s.type_code,
            s.category,
            (s.centroid[0] + dx, s.centroid[1] + dy),
            poly,
            s.triangles,
        )

    floors = tuple(
        Floor(f.name, f.level, f.elevation, tuple(move(s) for s in f.spaces), f.portals)
        for f in b.floors
    )
    return Building(b.name, floors, dict(b.metadata))


def _check_overrides(overrides: Mapping[str, str] | None) -> None:
    for k, v in (overrides or {}).items():
        try:
            SpaceCategory(v)
        except ValueError:
            raise FloorPlanError(
                f"override {k!r}: unknown category {v!r}; use one of "
                f"{[c.value for c in SpaceCategory]}",
                code="invalid-override",
                field=f"type_overrides.{k}",
            ) from None


def _f(v: float) -> str:
    return repr(float(v))


def _dump_space(fel: Any, s: Space, portals: list[Portal], scale: float) -> None:
    """One ``<space>``: contour (centroid, extent, points with the closing point repeated),
    its outgoing portals and its triangles."""
    sel = ET.SubElement(
        fel, "space", {"type": s.type_code, "name": s.name, "category": s.category.value}
    )
    cel = ET.SubElement(sel, "contour")
    ET.SubElement(cel, "centroid", {"x": _f(s.centroid[0] / scale), "y": _f(s.centroid[1] / scale)})
    pts = s.contour / scale
    if len(pts):
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        ET.SubElement(
            cel,
            "extent",
            {"minx": _f(lo[0]), "miny": _f(lo[1]), "maxx": _f(hi[0]), "maxy": _f(hi[1])},
        )
        for x, y in np.vstack([pts, pts[:1]]).tolist():
            ET.SubElement(cel, "point", {"x": _f(x), "y": _f(y)})
    for p in portals:
        _dump_portal(sel, p)
    for v0, v1, v2 in s.triangles:
        ET.SubElement(sel, "triangle", {"v0": str(v0), "v1": str(v1), "v2": str(v2)})


def _dump_portal(sel: Any, p: Portal) -> None:
    attrs = {"type": p.kind.value, "class": p.portal_class.value, "target": p.target}
    if p.direction is not None:
        attrs["direction"] = p.direction.value.upper()
    pel = ET.SubElement(sel, "portal", attrs)
    if p.edge_index is None:
        return
    ea = {"index": str(p.edge_index)}
    for key, v in (("param", p.param), ("minparam", p.min_param), ("maxparam", p.max_param)):
        if v is not None:
            ea[key] = _f(v)
    ET.SubElement(pel, "edge", ea)


def dump_thesis_xml(
    building: Building, *, units: str | float = "m", corpus_name: str = "OIL", origin: str = "keep"
) -> bytes:
    """Write ``building`` as thesis XML (coordinates divided by ``units``' metres-per-unit).

    ``origin="restore"`` adds back the ``origin_x``/``origin_y`` shift recorded in the
    metadata by ``load_thesis_xml(origin=...)``.

    Written: corpus/building/floor (name, level, elevation)/space (type, name, category)/
    contour (centroid, extent, points with the closing point repeated), portals, triangles.
    Not representable and dropped: polygon holes and building metadata.

    Parameters
    ----------
    building : Building
    units : str or float, default "m"
        The units to write in.
    corpus_name : str, default "OIL"
    origin : {"keep", "restore"}, default "keep"

    Returns
    -------
    bytes
        A UTF-8 XML document with its declaration.

    Examples
    --------
    >>> xml = dump_thesis_xml(Building.example())
    >>> xml.splitlines()[1], xml.count(b"<space "), xml.count(b"<portal ")
    (b'<corpus name="OIL">', 4, 8)
    """
    scale = metres_per_unit(units)
    if origin == "restore" and "origin_x" in building.metadata:
        building = translate_building(
            building,
            float(building.metadata["origin_x"]),
            float(building.metadata.get("origin_y", 0.0)),
        )
    elif origin not in ("keep", "restore"):
        raise ValueError(f"origin must be 'keep' or 'restore', got {origin!r}")
    root = ET.Element("corpus", {"name": corpus_name})
    bel = ET.SubElement(root, "building", {"name": building.name})
    for fl in building.floors:
        fel = ET.SubElement(
            bel,
            "floor",
            {"name": fl.name, "level": str(fl.level), "elevation": _f(fl.elevation / scale)},
        )
        by_source: dict[str, list[Portal]] = {}
        for p in fl.portals:
            by_source.setdefault(p.source, []).append(p)
        for s in fl.spaces:
            _dump_space(fel, s, by_source.get(s.name, []), scale)
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)
