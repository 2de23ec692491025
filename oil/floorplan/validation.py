"""Validation and repair of a parsed Building, with a report for the caller.

:func:`validate_and_repair` checks and, where it safely can, repairs what floor-plan sources
get wrong (thesis §7.1 conventions). Every change is reported as a :class:`ValidationIssue`:

* ``repaired`` — the input was fixed: duplicate contour points (consecutive ones and a
  closing point repeating the first) removed, with portal edge indices and triangle indices
  remapped; duplicate portals and triangles removed; portal params clamped into [0, 1];
  ``min_param > max_param`` swapped; missing centroids recomputed; self-intersecting polygons
  replaced by shapely ``make_valid`` when that gives one polygon of similar area (portals
  re-projected onto the new contour); missing vertical directions inferred from floor levels;
  portals listed on the wrong floor moved; missing partners synthesised (opt-in).
* ``warning`` — kept as is but suspicious: a portal without a partner (thesis §7.1.2 expects a
  pair, one per source space), a partner of another kind or direction, or at another position;
  a horizontal portal farther than ``partner_tolerance`` from its target's boundary;
  two spaces of a floor overlapping by more than ``overlap_tolerance`` of the smaller one.
* ``error`` — an item was invalid and *dropped* (the import still succeeds): a portal whose
  edge index is out of range, whose target or source does not exist, or which is unusable;
  a triangle referencing invalid indices.

Unrecoverable input raises :class:`~oil.floorplan.errors.FloorPlanError` naming the space:
a name, type code, level or elevation outside :mod:`oil.floorplan.limits`, duplicate space
names, non-finite coordinates, a polygon with fewer than three distinct points, a
self-intersecting polygon that cannot be repaired, a space with neither polygon nor centroid.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, replace
from itertools import chain
from typing import Any, Literal, cast

import numpy as np
import shapely
from shapely.geometry import Polygon

from oil.floorplan.errors import FloorPlanError
from oil.floorplan.limits import elevation_problem, level_problem, name_problem, type_code_problem
from oil.floorplan.model import Building, Direction, Floor, Portal, PortalKind, Space

Severity = Literal["repaired", "warning", "error"]


@dataclass(frozen=True, slots=True)
class ValidationIssue:
    """One entry of an import report.

    Parameters
    ----------
    severity : {"repaired", "warning", "error"}
        ``repaired``: changed and kept; ``warning``: kept as is; ``error``: dropped.
    code : str
        Machine-readable kind ("missing-partner", "unknown-target", ...).
    message : str
    space, field : str, optional
        The space and the field concerned.

    Examples
    --------
    >>> i = ValidationIssue("warning", "missing-partner", "no reverse portal", "R1")
    >>> i.as_dict()["severity"], i.as_dict()["space"]
    ('warning', 'R1')
    """

    severity: Severity
    code: str
    message: str
    space: str | None = None
    field: str | None = None

    def as_dict(self) -> dict[str, str | None]:
        """The issue as a JSON-ready dict (the import endpoint's report entries)."""
        return {
            "severity": self.severity,
            "code": self.code,
            "message": self.message,
            "space": self.space,
            "field": self.field,
        }


@dataclass(frozen=True, slots=True)
class ImportResult:
    """A parsed, validated building and the report of what was repaired or dropped.

    Parameters
    ----------
    building : Building
        The repaired building.
    report : tuple of ValidationIssue
        What was repaired, warned about or dropped, in the order found.

    Examples
    --------
    >>> res = validate_and_repair(Building.example())
    >>> res.counts(), res.issues("error")
    ({'repaired': 0, 'warning': 0, 'error': 0}, ())
    """

    building: Building
    report: tuple[ValidationIssue, ...] = ()

    def issues(
        self, severity: Severity | None = None, code: str | None = None
    ) -> tuple[ValidationIssue, ...]:
        """The report's entries of one ``severity`` and/or ``code`` (all by default)."""
        return tuple(
            i
            for i in self.report
            if (severity is None or i.severity == severity) and (code is None or i.code == code)
        )

    def counts(self) -> dict[str, int]:
        """Number of report entries per severity."""
        out = {"repaired": 0, "warning": 0, "error": 0}
        for i in self.report:
            out[i.severity] = out.get(i.severity, 0) + 1
        return out


@dataclass(frozen=True, slots=True)
class RepairOptions:
    """Tolerances of :func:`validate_and_repair` (metres unless stated).

    Parameters
    ----------
    point_tolerance : float, default 1e-9
        Contour points closer than this are duplicates.
    partner_tolerance : float, default 0.5
        Largest distance between a portal and its reverse portal.
    area_tolerance : float, default 0.05
        Largest relative area change accepted from ``make_valid``.
    synthesize_partners : bool, default False
        Create a missing reverse portal when it can be placed.
    overlap_tolerance : float, default 0.05
        Warn when two spaces share more than this fraction of the smaller.

    Examples
    --------
    >>> RepairOptions(synthesize_partners=True).partner_tolerance
    0.5
    """

    point_tolerance: float = 1e-9  #: contour points closer than this are duplicates
    partner_tolerance: float = 0.5  #: max distance between a portal and its partner
    area_tolerance: float = 0.05  #: max relative area change accepted from make_valid
    synthesize_partners: bool = False  #: create a missing reverse portal when it can be placed
    overlap_tolerance: float = 0.05  #: warn when two spaces share more than this of the smaller


# --------------------------------------------------------------------------------------------
# Contour helpers (vectorised over edges)


def locate_on_contour(contour: np.ndarray, point: np.ndarray) -> tuple[int, float, float]:
    """Nearest edge of a contour to ``point``, and where on it.

    Parameters
    ----------
    contour : ndarray, shape (n, 2)
        Contour points without the closing point; edge ``i`` runs from point ``i`` to
        ``i + 1`` (wrapping).
    point : ndarray, shape (2,)

    Returns
    -------
    edge : int
        Index of the nearest edge.
    param : float
        Position of the nearest point along it, in [0, 1].
    distance : float
        Distance from ``point`` to that edge.

    Examples
    --------
    >>> square = np.array([[0, 0], [4, 0], [4, 4], [0, 4]])
    >>> locate_on_contour(square, np.array([5.0, 1.0]))
    (1, 0.25, 1.0)
    """
    a = np.asarray(contour, dtype=float)
    b = np.roll(a, -1, axis=0)
    ab = b - a
    p = np.asarray(point, dtype=float)
    den = np.einsum("ij,ij->i", ab, ab)
    t = np.where(den > 0, np.einsum("ij,ij->i", p - a, ab) / np.where(den > 0, den, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    d = np.linalg.norm(a + ab * t[:, None] - p, axis=1)
    i = int(np.argmin(d))
    return i, float(t[i]), float(d[i])


def portal_points(
    space: Space, portal: Portal, contour: np.ndarray | None = None
) -> np.ndarray | None:
    """World position of a portal on its source contour.

    Parameters
    ----------
    space : Space
        The portal's source space.
    portal : Portal
    contour : ndarray, optional
        ``space.contour``, when the caller has it already.

    Returns
    -------
    ndarray or None
        Shape (1, 2) for a door (``param``), (2, 2) for an implicit segment
        (``min_param``, ``max_param``); None without a position.

    Examples
    --------
    >>> b = Building.example()
    >>> door = b.portals()[0]
    >>> door.source, door.target, portal_points(b.spaces()["R1"], door).tolist()
    ('R1', 'C', [[4.0, 5.0]])
    """
    if space.polygon is None or portal.edge_index is None:
        return None
    c = space.contour if contour is None else contour
    n = len(c)
    if not 0 <= portal.edge_index < n:
        return None
    a, b = c[portal.edge_index], c[(portal.edge_index + 1) % n]
    if (
        portal.min_param is not None
        and portal.max_param is not None
        and (portal.kind is PortalKind.IMPLICIT or portal.param is None)
    ):
        t = np.array([[portal.min_param], [portal.max_param]], dtype=float)
    elif portal.param is not None:
        t = np.array([[portal.param]], dtype=float)
    else:
        return None
    return a + (b - a) * t


def _dedupe_ring(pts: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Drop consecutive (cyclic) duplicate points. Returns (points, old→new point index,
    old edge → new edge index, -1 for a zero-length edge)."""
    n = len(pts)
    # Slices, not np.roll (the same differences; np.roll's set-up costs more than the
    # arithmetic on a ring of a few points, run once per space of a 10,000-room plan).
    prev = np.concatenate((pts[-1:], pts[:-1]))
    step = np.linalg.norm(pts - prev, axis=1)
    keep = step > tol
    keep[0] = True
    kept = np.flatnonzero(keep)
    # trailing points equal to the first one (closing duplicates) are dropped too
    while len(kept) > 1 and np.linalg.norm(pts[kept[-1]] - pts[0]) <= tol:
        keep[kept[-1]] = False
        kept = kept[:-1]
    new_idx = np.cumsum(keep) - 1
    tail = (np.arange(n) > kept[-1]) & (np.linalg.norm(pts - pts[0], axis=1) <= tol)
    new_idx[tail] = 0
    degenerate = np.linalg.norm(np.concatenate((pts[1:], pts[:1])) - pts, axis=1) <= tol
    edge_map = np.where(degenerate, -1, new_idx)
    return pts[keep], new_idx, edge_map


def clean_spaces(spaces: tuple[Space, ...] | list[Space], tol: float) -> np.ndarray:
    """Which spaces :meth:`_Repairer.repair_space` would return unchanged and unreported,
    by array operations over all of them (shapely 2, numpy; no per-space call).

    A space is clean when it has a non-empty polygon whose exterior's points are finite,
    at least 3 and cyclically distinct (no step of ``tol`` or less, the closing point
    aside: ``_dedupe_ring`` is then the identity), the polygon is valid, its triangles (a
    tuple) need nothing (:func:`_clean_triangles`) and its centroid is finite. Everything
    else (a repair, a report entry or an error) is left to the per-space path.

    Parameters
    ----------
    spaces : sequence of Space
    tol : float
        ``RepairOptions.point_tolerance``.

    Returns
    -------
    ndarray of bool, shape (len(spaces),)

    Examples
    --------
    >>> b = Building.example()
    >>> clean_spaces(b.floors[0].spaces, 1e-9).all()
    np.True_
    """
    n = len(spaces)
    ok = np.zeros(n, dtype=bool)
    if not n:
        return ok
    polys = np.array([s.polygon for s in spaces], dtype=object)
    cand = np.array(
        [s.polygon is not None and isinstance(s.triangles, tuple) for s in spaces], dtype=bool
    )
    centroids = np.array([s.centroid for s in spaces], dtype=float).reshape(n, 2)
    cand &= np.isfinite(centroids).all(axis=1)
    idx = np.flatnonzero(cand)
    if not len(idx):
        return ok
    geoms = polys[idx]
    cand_ok = ~shapely.is_empty(geoms)
    pts, owner = shapely.get_coordinates(shapely.get_exterior_ring(geoms), return_index=True)
    counts = np.bincount(owner, minlength=len(geoms))
    ends = np.cumsum(counts)  # one past each ring's closing point
    bad = ~np.isfinite(pts).all(axis=1)  # the closing point included
    cand_ok &= np.bincount(owner, weights=bad, minlength=len(geoms)) == 0
    # drop each ring's closing point, as repair_space does (shapely rings are closed)
    keep = np.ones(len(pts), dtype=bool)
    keep[ends[counts > 1] - 1] = False
    pts, owner = pts[keep], owner[keep]
    m = np.bincount(owner, minlength=len(geoms))
    cand_ok &= m >= 3
    # the cyclic predecessor of each point inside its ring: the previous point, or the
    # ring's last point for its first one
    first = np.cumsum(m) - m
    prev = np.arange(len(pts)) - 1
    has = m > 0
    prev[first[has]] = first[has] + m[has] - 1
    with np.errstate(invalid="ignore"):
        step = np.linalg.norm(pts - pts[prev], axis=1) if len(pts) else np.zeros(0)
    dup = ~(step > tol)  # NaN steps count as duplicates (those rings are not finite)
    cand_ok &= np.bincount(owner, weights=dup, minlength=len(geoms)) == 0
    cand_ok &= _clean_triangles([spaces[k].triangles for k in idx], m)
    sub = np.flatnonzero(cand_ok)
    cand_ok[sub] = shapely.is_valid(geoms[sub])
    ok[idx] = cand_ok
    return ok


def _clean_triangles(tris: list[tuple[Any, ...]], m: np.ndarray) -> np.ndarray:
    """Whether each space's triangles come out of ``remap_triangles`` as they went in, for
    rings of ``m`` points that the dedupe leaves alone: tuples of three Python ints within
    0..m-1, three distinct indices, no two triangles of a space on the same three points.
    Any other element type anywhere sends every space with triangles to the per-space path
    (which would rebuild them as int tuples)."""
    counts = np.fromiter(map(len, tris), dtype=np.int64, count=len(tris))
    if not counts.any():
        return np.ones(len(tris), dtype=bool)
    flat = [t for ts in tris for t in ts]
    if (
        set(map(type, flat)) != {tuple}
        or set(map(len, flat)) != {3}
        or set(map(type, chain.from_iterable(flat))) != {int}
    ):
        return counts == 0
    t = np.array(flat, dtype=np.int64)
    owner = np.repeat(np.arange(len(tris)), counts)
    bad = ((t < 0) | (t >= m[owner][:, None])).any(axis=1)
    bad |= (t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 0] == t[:, 2])
    # a duplicate: the same space and the same three points (frozenset keys, as sorted rows)
    _, inverse, seen = np.unique(
        np.column_stack((owner, np.sort(t, axis=1))),
        axis=0,
        return_inverse=True,
        return_counts=True,
    )
    bad |= seen[inverse.reshape(-1)] > 1
    return np.bincount(owner, weights=bad, minlength=len(tris)) == 0


def exceeds(distance: float, tolerance: float) -> bool:
    """Whether ``distance`` is beyond ``tolerance`` at the millimetre the report prints
    (``0.5004 m`` is ``0.500 m``: within a 0.5 m tolerance, not a warning).

    Parameters
    ----------
    distance, tolerance : float
        In metres.

    Returns
    -------
    bool

    Examples
    --------
    >>> exceeds(0.5004, 0.5), exceeds(0.5006, 0.5), exceeds(0.2, 0.5)
    (False, True, False)
    """
    return round(distance, 3) > tolerance


def _portal_key(p: Portal) -> tuple[object, ...]:
    return (
        p.source,
        p.target,
        p.kind,
        p.direction,
        p.edge_index,
        p.param,
        p.min_param,
        p.max_param,
    )


# --------------------------------------------------------------------------------------------


class _Repairer:
    def __init__(self, building: Building, options: RepairOptions) -> None:
        self.b = building
        self.o = options
        self.report: list[ValidationIssue] = []
        # per space: old edge -> new edge index (-1 dropped), or a geometric remap
        self.edge_maps: dict[str, np.ndarray] = {}
        self.old_spaces: dict[str, Space] = {}
        self.remapped: set[str] = set()  # spaces whose contour was rebuilt by make_valid
        self.contours: dict[str, np.ndarray] = {}  # repaired contours, cached for portals

    def add(
        self,
        severity: Severity,
        code: str,
        message: str,
        space: str | None = None,
        field: str | None = None,
    ) -> None:
        self.report.append(ValidationIssue(severity, code, message, space, field))

    # -- spaces ------------------------------------------------------------------------------

    def check_names(self) -> None:
        """Names, type codes, levels and elevations within :mod:`oil.floorplan.limits`;
        space and floor names unique."""
        self.check_limits()
        seen: set[str] = set()
        for f in self.b.floors:
            for s in f.spaces:
                if s.name in seen:
                    raise FloorPlanError(
                        f"duplicate space name {s.name!r}",
                        code="duplicate-space",
                        space=s.name,
                        field="name",
                    )
                seen.add(s.name)
        floor_names = [f.name for f in self.b.floors]
        if len(set(floor_names)) != len(floor_names):
            dup = next(n for n in floor_names if floor_names.count(n) > 1)
            raise FloorPlanError(
                f"duplicate floor name {dup!r}", code="duplicate-floor", field="floor.name"
            )

    def check_limits(self) -> None:
        problem = name_problem(self.b.name, "building") if self.b.name else None
        if problem:
            raise FloorPlanError(problem, code="invalid-name", field="building.name")
        for k, f in enumerate(self.b.floors):
            where = f"floors.{k}"
            for field, problem in (
                ("name", name_problem(f.name, "floor")),
                ("level", level_problem(f.level)),
                ("elevation", elevation_problem(f.elevation)),
            ):
                if problem:
                    raise FloorPlanError(
                        f"floor {f.name!r}: {problem}" if field != "name" else problem,
                        code="invalid-name" if field == "name" else f"invalid-{field}",
                        field=f"{where}.{field}",
                    )
            for i, s in enumerate(f.spaces):
                problem = name_problem(s.name, "space")
                if problem:
                    raise FloorPlanError(
                        problem, code="invalid-name", field=f"{where}.spaces.{i}.name"
                    )
                problem = type_code_problem(s.type_code)
                if problem:
                    raise FloorPlanError(
                        problem,
                        code="invalid-type-code",
                        space=s.name,
                        field=f"{where}.spaces.{i}.type_code",
                    )

    def repair_spaces(self, spaces: tuple[Space, ...]) -> tuple[Space, ...]:
        """:meth:`repair_space` over one floor's spaces, vectorised: the spaces that need
        nothing (:func:`clean_spaces`) come back as they are, without a per-space call; the
        others go through :meth:`repair_space`, in the floor's order, so the report and the
        first error raised are the ones the per-space loop gives."""
        self.old_spaces.update((s.name, s) for s in spaces)
        out = list(spaces)
        for k in np.flatnonzero(~clean_spaces(spaces, self.o.point_tolerance)).tolist():
            out[k] = self.repair_space(spaces[k])
        return tuple(out)

    def repair_space(self, s: Space) -> Space:
        self.old_spaces[s.name] = s
        centroid = s.centroid
        if s.polygon is None:
            if not all(math.isfinite(c) for c in centroid):
                raise FloorPlanError(
                    f"space {s.name!r} has neither a polygon nor a centroid",
                    code="missing-geometry",
                    space=s.name,
                    field="centroid",
                )
            if s.triangles:
                self.add(
                    "error",
                    "triangles-without-polygon",
                    f"{len(s.triangles)} triangles dropped: the space has no polygon",
                    s.name,
                    "triangles",
                )
                s = replace(s, triangles=())
            return s
        if s.polygon.is_empty:
            raise FloorPlanError(
                f"space {s.name!r}: empty polygon",
                code="degenerate-polygon",
                space=s.name,
                field="contour",
            )
        pts = shapely.get_coordinates(s.polygon.exterior)  # (n, 2), z dropped
        if not np.isfinite(pts).all():
            raise FloorPlanError(
                f"space {s.name!r} has non-finite contour coordinates",
                code="invalid-coordinate",
                space=s.name,
                field="contour",
            )
        pts = pts[:-1] if len(pts) > 1 else pts  # shapely's closing point
        n = len(pts)
        ring, new_idx, edge_map = (
            _dedupe_ring(pts, self.o.point_tolerance)
            if n
            else (pts, np.zeros(0, int), np.zeros(0, int))
        )
        if len(ring) < n:
            self.add(
                "repaired",
                "duplicate-points",
                f"{n - len(ring)} duplicate contour point(s) removed",
                s.name,
                "contour",
            )
        if len(ring) < 3:
            raise FloorPlanError(
                f"space {s.name!r}: polygon has fewer than 3 distinct points",
                code="degenerate-polygon",
                space=s.name,
                field="contour",
            )
        holes = [np.asarray(h.coords)[:, :2] for h in s.polygon.interiors]
        poly = Polygon(ring, holes) if len(ring) < n else s.polygon
        self.edge_maps[s.name] = edge_map
        tris = self.remap_triangles(s, new_idx, len(ring))
        if not poly.is_valid:
            poly, tris = self.make_valid(s, poly, ring, tris)
        if not all(math.isfinite(c) for c in centroid):
            c = poly.centroid
            centroid = (float(c.x), float(c.y))
            self.add(
                "repaired", "centroid-recomputed", "missing centroid recomputed", s.name, "centroid"
            )
        return replace(s, polygon=poly, triangles=tris, centroid=centroid)

    def remap_triangles(
        self, s: Space, new_idx: np.ndarray, m: int
    ) -> tuple[tuple[int, int, int], ...]:
        if not s.triangles:
            return ()
        t = np.asarray(s.triangles, dtype=np.int64).reshape(-1, 3)
        n = len(new_idx)
        bad = np.asarray(((t < 0) | (t >= n)).any(axis=1))
        mapped = np.where(bad[:, None], -1, new_idx[np.clip(t, 0, max(n - 1, 0))])
        degenerate = ~bad & (
            (mapped[:, 0] == mapped[:, 1])
            | (mapped[:, 1] == mapped[:, 2])
            | (mapped[:, 0] == mapped[:, 2])
        )
        if bad.any():
            self.add(
                "error",
                "triangle-index-out-of-range",
                f"{int(bad.sum())} triangle(s) referencing points outside 0..{n - 1} dropped",
                s.name,
                "triangles",
            )
        if degenerate.any():
            self.add(
                "repaired",
                "degenerate-triangles",
                f"{int(degenerate.sum())} degenerate triangle(s) dropped",
                s.name,
                "triangles",
            )
        ok = mapped[~bad & ~degenerate]
        out: list[tuple[int, int, int]] = []
        seen: set[frozenset[int]] = set()
        dups = 0
        for tri in ok.tolist():
            key = frozenset(tri)
            if key in seen:
                dups += 1
                continue
            seen.add(key)
            out.append((int(tri[0]), int(tri[1]), int(tri[2])))
        if dups:
            self.add(
                "repaired",
                "duplicate-triangles",
                f"{dups} duplicate triangle(s) removed",
                s.name,
                "triangles",
            )
        return tuple(out)

    def make_valid(
        self, s: Space, poly: Polygon, ring: np.ndarray, tris: tuple[tuple[int, int, int], ...]
    ) -> tuple[Polygon, tuple[tuple[int, int, int], ...]]:
        reason = shapely.is_valid_reason(poly)
        fixed = shapely.make_valid(poly)
        parts = sorted(
            (g for g in shapely.get_parts(fixed) if g.geom_type == "Polygon" and g.area > 0),
            key=lambda g: -g.area,
        )
        area = abs(poly.area)
        tol = self.o.area_tolerance
        # one polygon of similar area: slivers (other parts) below tol x its area are dropped
        rest = sum(g.area for g in parts[1:])
        ok = (
            bool(parts)
            and area > 0
            and rest <= tol * parts[0].area
            and (abs(parts[0].area - area) <= tol * parts[0].area)
        )
        if not ok:
            raise FloorPlanError(
                f"space {s.name!r}: invalid polygon ({reason}) cannot be repaired "
                f"(make_valid gives {len(parts)} polygon(s) of areas "
                f"{[round(g.area, 3) for g in parts[:4]]}, contour area {area:.3f})",
                code="invalid-polygon",
                space=s.name,
                field="contour",
            )
        new = parts[0]
        new_ring = np.asarray(new.exterior.coords)[:-1, :2]
        self.add(
            "repaired",
            "polygon-made-valid",
            f"invalid polygon ({reason}) repaired with make_valid; area "
            f"{area:.3f} -> {new.area:.3f}"
            + (f", {len(parts) - 1} sliver(s) of {rest:.3g} m2 dropped" if rest else ""),
            s.name,
            "contour",
        )
        self.remapped.add(s.name)
        # triangles: keep those whose three points are still contour points
        if tris:
            d = np.linalg.norm(ring[:, None, :] - new_ring[None, :, :], axis=2)
            idx = np.where(d.min(axis=1) <= max(self.o.point_tolerance, 1e-9), d.argmin(axis=1), -1)
            t = idx[np.asarray(tris)]
            keep = (t >= 0).all(axis=1)
            if not keep.all():
                self.add(
                    "error",
                    "triangles-dropped",
                    f"{int((~keep).sum())} triangle(s) dropped by the polygon repair",
                    s.name,
                    "triangles",
                )
            tris = tuple((int(r[0]), int(r[1]), int(r[2])) for r in t[keep])
        return new, tris

    def check_overlaps(self, floor: Floor) -> None:
        """Warn about spaces of one floor overlapping by more than ``overlap_tolerance`` of the
        smaller one (vectorised: STRtree candidates, one intersection call)."""
        polys = floor.polygons()
        has = np.array([p is not None for p in polys], dtype=bool)
        if has.sum() < 2:
            return
        idx = np.flatnonzero(has)
        geoms = polys[idx]
        i, j = shapely.STRtree(geoms).query(geoms, predicate="intersects")
        keep = i < j
        i, j = i[keep], j[keep]
        if not len(i):
            return
        inter = shapely.area(shapely.intersection(geoms[i], geoms[j]))
        smaller = np.minimum(shapely.area(geoms[i]), shapely.area(geoms[j]))
        frac = inter / np.where(smaller > 0, smaller, 1.0)
        for a, b, f, ar in zip(
            i[frac > self.o.overlap_tolerance].tolist(),
            j[frac > self.o.overlap_tolerance].tolist(),
            frac[frac > self.o.overlap_tolerance].tolist(),
            inter[frac > self.o.overlap_tolerance].tolist(),
            strict=True,
        ):
            sa, sb = floor.spaces[idx[a]].name, floor.spaces[idx[b]].name
            self.add(
                "warning",
                "spaces-overlap",
                f"spaces {sa!r} and {sb!r} overlap by {ar:.3f} m2 ({100 * f:.1f} % of the smaller)",
                sa,
                "polygon",
            )

    # -- portals -----------------------------------------------------------------------------

    def fix_portal(
        self, p: Portal, spaces: dict[str, Space], floor_of: dict[str, Floor]
    ) -> Portal | None:
        """The repaired portal, or None when it must be dropped (each case reported)."""
        where = f"portal {p.source}->{p.target}"
        if not self.ends_ok(p, spaces, where):
            return None
        fixed: Portal | None = p
        if p.edge_index is not None:
            fixed = self.fix_edge(p, spaces[p.source], where)
        elif not p.is_vertical:
            self.add(
                "warning",
                "portal-without-position",
                f"{where}: horizontal portal without an edge position",
                p.source,
                "portal.edge",
            )
        if fixed is None:
            return None
        if fixed.is_vertical:
            return self.fix_vertical(fixed, floor_of, where)
        return self.fix_horizontal(fixed, floor_of, where)

    def ends_ok(self, p: Portal, spaces: dict[str, Space], where: str) -> bool:
        """Both spaces exist and differ (otherwise reported)."""
        if p.source not in spaces:
            self.add(
                "error",
                "unknown-source",
                f"{where}: source space does not exist; dropped",
                p.source,
                "portal.source",
            )
            return False
        if p.target not in spaces:
            self.add(
                "error",
                "unknown-target",
                f"{where}: target space does not exist; dropped",
                p.source,
                "portal.target",
            )
            return False
        if p.source == p.target:
            self.add(
                "error",
                "self-portal",
                f"{where}: portal onto its own space; dropped",
                p.source,
                "portal.target",
            )
            return False
        return True

    def fix_edge(self, p: Portal, src: Space, where: str) -> Portal | None:
        """The portal's edge position checked and carried onto the repaired contour: through
        the dedupe map, or re-projected after make_valid."""
        name = p.source
        assert p.edge_index is not None
        old = self.old_spaces.get(name, src)
        n_old = len(old.contour)
        if old.polygon is None or not 0 <= p.edge_index < n_old:
            self.add(
                "error",
                "edge-index-out-of-range",
                f"{where}: edge index {p.edge_index} outside 0..{n_old - 1}; dropped",
                name,
                "portal.edge.index",
            )
            return None
        q = self.fix_params(p, name, where)
        if q is None:
            return None
        if name in self.remapped:
            return self.reproject(q, old, src, where)
        emap = self.edge_maps.get(name)
        if emap is None or q.edge_index is None:
            return q
        e = int(emap[q.edge_index])
        if e < 0:
            self.add(
                "error",
                "portal-on-degenerate-edge",
                f"{where}: lies on a zero-length edge {q.edge_index}; dropped",
                name,
                "portal.edge.index",
            )
            return None
        return replace(q, edge_index=e) if e != q.edge_index else q

    def fix_vertical(self, p: Portal, floor_of: dict[str, Floor], where: str) -> Portal:
        """A vertical portal's direction: inferred from the floor levels when missing;
        a mismatch or the same level reported."""
        lf, lt = floor_of[p.source].level, floor_of[p.target].level
        implied = Direction.UP if lt > lf else Direction.DOWN if lt < lf else None
        if p.direction is None and implied is not None:
            self.add(
                "repaired",
                "direction-inferred",
                f"{where}: missing direction set to {implied.value.upper()} from the floor levels",
                p.source,
                "portal.direction",
            )
            return replace(p, direction=implied)
        if implied is None:
            self.add(
                "warning",
                "vertical-same-level",
                f"{where}: vertical portal between spaces on the same level",
                p.source,
                "portal.target",
            )
        elif p.direction is not implied:
            assert p.direction is not None
            self.add(
                "warning",
                "direction-mismatch",
                f"{where}: direction {p.direction.value.upper()} but the target is "
                f"{'above' if implied is Direction.UP else 'below'}",
                p.source,
                "portal.direction",
            )
        return p

    def fix_horizontal(self, p: Portal, floor_of: dict[str, Floor], where: str) -> Portal:
        """A horizontal portal has no direction (removed) and stays on its floor (reported)."""
        if p.direction is not None:
            self.add(
                "repaired",
                "direction-dropped",
                f"{where}: horizontal portal had a direction; removed",
                p.source,
                "portal.direction",
            )
            p = replace(p, direction=None)
        if floor_of[p.source].name != floor_of[p.target].name:
            self.add(
                "warning",
                "horizontal-across-floors",
                f"{where}: horizontal portal to a space on another floor",
                p.source,
                "portal.target",
            )
        return p

    def fix_params(self, p: Portal, name: str, where: str) -> Portal | None:
        """The portal's edge parameters repaired, or None (dropped) when one is not a number:
        each in [0, 1], an ordered and complete range, and what its kind needs (a position for
        an explicit portal, a range for an implicit one)."""
        vals = {"param": p.param, "min_param": p.min_param, "max_param": p.max_param}
        if not self.params_finite(vals, name, where):
            return None
        changes = self.clamp_params(vals, name, where)
        lo, hi = self.fix_range(vals, changes, name, where)
        if p.kind is PortalKind.EXPLICIT and vals["param"] is None:
            self.param_from_range(lo, hi, changes, name, where)
        if p.kind is PortalKind.IMPLICIT and lo is None:
            self.range_from_param(vals["param"], changes, name, where)
        return replace(p, **cast(dict[str, Any], changes)) if changes else p

    def params_finite(self, vals: dict[str, float | None], name: str, where: str) -> bool:
        """False (and an error reported) when a given parameter is not a finite number."""
        for k, v in vals.items():
            if v is not None and not math.isfinite(v):
                self.add(
                    "error",
                    "invalid-param",
                    f"{where}: {k} is not a number; dropped",
                    name,
                    f"portal.edge.{k.replace('_', '')}",
                )
                return False
        return True

    def clamp_params(
        self, vals: dict[str, float | None], name: str, where: str
    ) -> dict[str, float | None]:
        """Parameters outside [0, 1] clamped, in ``vals`` and in the returned changes."""
        changes: dict[str, float | None] = {}
        for k, v in vals.items():
            if v is not None and not 0.0 <= v <= 1.0:
                c = min(max(v, 0.0), 1.0)
                changes[k] = c
                vals[k] = c
                self.add(
                    "repaired",
                    "param-clamped",
                    f"{where}: {k} {v:g} clamped to {c:g}",
                    name,
                    f"portal.edge.{k.replace('_', '')}",
                )
        return changes

    def fix_range(
        self,
        vals: dict[str, float | None],
        changes: dict[str, float | None],
        name: str,
        where: str,
    ) -> tuple[float | None, float | None]:
        """A reversed range swapped and a half range completed (into ``changes``); the range's
        two ends as given, or both the one given end when only one was."""
        lo, hi = vals["min_param"], vals["max_param"]
        if lo is not None and hi is not None and lo > hi:
            changes["min_param"], changes["max_param"] = hi, lo
            self.add(
                "repaired",
                "params-swapped",
                f"{where}: minparam > maxparam; swapped",
                name,
                "portal.edge.minparam",
            )
        if (lo is None) != (hi is None):
            v = lo if lo is not None else hi
            changes["min_param"] = changes["max_param"] = v
            self.add(
                "repaired",
                "param-completed",
                f"{where}: only one of minparam/maxparam given; used for both",
                name,
                "portal.edge.minparam",
            )
            lo = hi = v
        return lo, hi

    def param_from_range(
        self,
        lo: float | None,
        hi: float | None,
        changes: dict[str, float | None],
        name: str,
        where: str,
    ) -> None:
        """An explicit portal without param: the centre of its range, else a warning."""
        if lo is not None and hi is not None:
            changes["param"] = 0.5 * (min(lo, hi) + max(lo, hi))
            self.add(
                "repaired",
                "param-from-range",
                f"{where}: explicit portal without param; centre of its range used",
                name,
                "portal.edge.param",
            )
        else:
            self.add(
                "warning",
                "portal-without-position",
                f"{where}: explicit portal edge without param",
                name,
                "portal.edge.param",
            )

    def range_from_param(
        self, param: float | None, changes: dict[str, float | None], name: str, where: str
    ) -> None:
        """An implicit portal without range: its single param as the range, else the whole
        edge."""
        if param is not None:
            changes["min_param"] = changes["max_param"] = param
            self.add(
                "repaired",
                "range-from-param",
                f"{where}: implicit portal with a single param; used as its range",
                name,
                "portal.edge.minparam",
            )
        else:
            changes["min_param"], changes["max_param"] = 0.0, 1.0
            self.add(
                "repaired",
                "range-defaulted",
                f"{where}: implicit portal without params; whole edge assumed",
                name,
                "portal.edge.minparam",
            )

    def reproject(self, p: Portal, old: Space, new: Space, where: str) -> Portal | None:
        pts = portal_points(old, p)
        if pts is None:
            return p
        contour = new.contour
        mid = pts.mean(axis=0)
        e, _, _ = locate_on_contour(contour, mid)
        a, b = contour[e], contour[(e + 1) % len(contour)]
        ab = b - a
        t = np.clip((pts - a) @ ab / max(float(ab @ ab), 1e-300), 0.0, 1.0)
        if len(t) == 1:
            return replace(p, edge_index=e, param=float(t[0]))
        lo, hi = float(t.min()), float(t.max())
        return replace(
            p,
            edge_index=e,
            min_param=lo,
            max_param=hi,
            param=p.param if p.param is None else 0.5 * (lo + hi),
        )

    # -- partners ----------------------------------------------------------------------------

    def check_partners(
        self, portals: list[Portal], spaces: dict[str, Space], floor_of: dict[str, Floor]
    ) -> list[Portal]:
        by_pair: dict[tuple[str, str], list[Portal]] = defaultdict(list)
        for p in portals:
            by_pair[(p.source, p.target)].append(p)
        extra: list[Portal] = []
        xy = {id(p): self.points(p, spaces) for p in portals}  # positions, computed once
        self.check_on_targets(portals, spaces, xy)
        for p in portals:
            where = f"portal {p.source}->{p.target}"
            back = by_pair.get((p.target, p.source), [])
            if not back:
                made = self.missing_partner(p, spaces, where)
                if made is not None:
                    extra.append(made)
                    by_pair[(made.source, made.target)].append(made)
                continue
            same = [q for q in back if q.kind is p.kind]
            if not same:
                self.add(
                    "warning",
                    "partner-kind-mismatch",
                    f"{where}: the reverse portal(s) are {sorted({q.kind.value for q in back})}"
                    f", not {p.kind.value}",
                    p.source,
                    "portal.type",
                )
                continue
            if p.is_vertical:
                if not any(
                    q.direction is not None
                    and p.direction is not None
                    and q.direction is not p.direction
                    for q in same
                ):
                    self.add(
                        "warning",
                        "partner-direction-mismatch",
                        f"{where}: the reverse portal does not have the opposite direction",
                        p.source,
                        "portal.direction",
                    )
                continue
            self.check_partner_position(p, same, xy, where)
        return extra

    def missing_partner(self, p: Portal, spaces: dict[str, Space], where: str) -> Portal | None:
        """The reverse portal synthesised (when the options say so and it can be), else a
        warning that it is missing."""
        made = self.synthesize(p, spaces) if self.o.synthesize_partners else None
        if made is not None:
            self.add(
                "repaired",
                "partner-synthesised",
                f"{where}: missing reverse portal {p.target}->{p.source} created",
                p.target,
                "portal",
            )
        else:
            self.add(
                "warning",
                "missing-partner",
                f"{where}: no reverse portal {p.target}->{p.source}",
                p.source,
                "portal.target",
            )
        return made

    def check_partner_position(
        self, p: Portal, same: list[Portal], xy: dict[int, np.ndarray | None], where: str
    ) -> None:
        """A warning when no reverse portal of the same kind lies within the partner tolerance
        of ``p`` (segments match in either orientation)."""
        tol = self.o.partner_tolerance
        mine = xy[id(p)]
        theirs = [xy.get(id(q)) for q in same]
        if mine is None or any(t is None for t in theirs):
            return  # a side without position: nothing to compare
        cand = [t for t in theirs if t is not None and len(t) == len(mine)]
        if not cand:
            return
        th = np.stack(cand)  # (m, L, 2)
        d = np.minimum(
            np.linalg.norm(th - mine, axis=2).max(axis=1),
            np.linalg.norm(th[:, ::-1] - mine, axis=2).max(axis=1),
        )
        best = float(d.min())
        if exceeds(best, tol):
            self.add(
                "warning",
                "partner-position-mismatch",
                f"{where}: reverse portal is {best:.3f} m away (tolerance {tol} m)",
                p.source,
                "portal.edge",
            )

    def points(self, p: Portal, spaces: dict[str, Space]) -> np.ndarray | None:
        s = spaces[p.source]
        if s.polygon is None:
            return None
        c = self.contours.get(p.source)
        if c is None:
            c = self.contours[p.source] = s.contour
        return portal_points(s, p, c)

    def check_on_targets(
        self, portals: list[Portal], spaces: dict[str, Space], xy: dict[int, np.ndarray | None]
    ) -> None:
        """Horizontal portals should lie on their target's boundary (a shared wall): one
        vectorised distance call over every portal end point."""
        owner, pts, bounds = [], [], []
        boundary: dict[str, object] = {}
        for k, p in enumerate(portals):
            tgt = spaces[p.target]
            pxy = xy.get(id(p))
            if p.is_vertical or tgt.polygon is None or pxy is None:
                continue
            if p.target not in boundary:
                boundary[p.target] = tgt.polygon.boundary
            owner.extend([k] * len(pxy))
            pts.append(pxy)
            bounds.extend([boundary[p.target]] * len(pxy))
        if not owner:
            return
        d = shapely.distance(shapely.points(np.vstack(pts)), np.array(bounds, dtype=object))
        worst = np.zeros(len(portals))
        np.maximum.at(worst, np.asarray(owner), d)
        beyond = [exceeds(float(w), self.o.partner_tolerance) for w in worst]
        for k in np.flatnonzero(beyond).tolist():
            p = portals[k]
            self.add(
                "warning",
                "portal-off-target",
                f"portal {p.source}->{p.target}: the portal is {worst[k]:.3f} m from the "
                f"target's boundary (tolerance {self.o.partner_tolerance} m)",
                p.source,
                "portal.edge",
            )

    def synthesize(self, p: Portal, spaces: dict[str, Space]) -> Portal | None:
        if p.is_vertical:
            d = (
                None
                if p.direction is None
                else (Direction.DOWN if p.direction is Direction.UP else Direction.UP)
            )
            return Portal(p.target, p.source, p.kind, direction=d)
        pts = portal_points(spaces[p.source], p)
        tgt = spaces[p.target]
        if pts is None or tgt.polygon is None:
            return None
        contour = tgt.contour
        e, _, dist = locate_on_contour(contour, pts.mean(axis=0))
        a, b = contour[e], contour[(e + 1) % len(contour)]
        ab = b - a
        t = (pts - a) @ ab / max(float(ab @ ab), 1e-300)
        proj = a + np.clip(t, 0, 1)[:, None] * ab
        if dist > self.o.partner_tolerance or (
            np.linalg.norm(proj - pts, axis=1).max() > self.o.partner_tolerance
        ):
            return None
        t = np.clip(t, 0.0, 1.0)
        if len(t) == 1:
            return Portal(p.target, p.source, p.kind, edge_index=e, param=float(t[0]))
        return Portal(
            p.target,
            p.source,
            p.kind,
            edge_index=e,
            min_param=float(t.min()),
            max_param=float(t.max()),
        )

    # -- driver ------------------------------------------------------------------------------

    def run(self) -> Building:
        self.check_names()
        floors = [replace(f, spaces=self.repair_spaces(f.spaces)) for f in self.b.floors]
        for f in floors:
            self.check_overlaps(f)
        spaces = {s.name: s for f in floors for s in f.spaces}
        floor_of = {s.name: f for f in floors for s in f.spaces}
        fixed: list[Portal] = []
        for f in floors:
            for p in f.portals:
                q = self.fix_portal(p, spaces, floor_of)
                if q is None:
                    continue
                if floor_of[q.source].name != f.name:
                    self.add(
                        "repaired",
                        "portal-floor",
                        f"portal {q.source}->{q.target} listed on floor {f.name!r}, moved "
                        f"to {floor_of[q.source].name!r}",
                        q.source,
                        "portal.source",
                    )
                fixed.append(q)
        seen: set[tuple[object, ...]] = set()
        unique: list[Portal] = []
        for p in fixed:
            k = _portal_key(p)
            if k in seen:
                self.add(
                    "repaired",
                    "duplicate-portal",
                    f"duplicate portal {p.source}->{p.target} ({p.kind.value}) removed",
                    p.source,
                    "portal",
                )
                continue
            seen.add(k)
            unique.append(p)
        unique.extend(self.check_partners(unique, spaces, floor_of))
        per_floor: dict[str, list[Portal]] = defaultdict(list)
        for p in unique:
            per_floor[floor_of[p.source].name].append(p)
        out = [replace(f, portals=tuple(per_floor.get(f.name, ()))) for f in floors]
        out.sort(key=lambda f: f.level)
        return replace(self.b, floors=tuple(out))


def validate_and_repair(
    building: Building, *, options: RepairOptions | None = None, **kwargs: float | bool
) -> ImportResult:
    """Validate ``building`` and repair what can be repaired; see the module docstring.

    Parameters
    ----------
    building : Building
    options : RepairOptions, optional
        Tolerances; the defaults of :class:`RepairOptions` without it.
    **kwargs
        Overrides of ``options``'s fields, e.g. ``synthesize_partners=True``.

    Returns
    -------
    ImportResult
        The repaired building and the report.

    Examples
    --------
    A portal without its reverse is reported, or synthesised on request:

    >>> from dataclasses import replace
    >>> b = Building.example()
    >>> f = b.floors[0]
    >>> one_way = replace(b, floors=(replace(f, portals=f.portals[:-1]),))
    >>> [(i.severity, i.code, i.space) for i in validate_and_repair(one_way).report]
    [('warning', 'missing-partner', 'R1')]
    >>> fixed = validate_and_repair(one_way, synthesize_partners=True)
    >>> fixed.counts()["repaired"], len(fixed.building.portals())
    (1, 8)
    """
    opts = replace(options or RepairOptions(), **cast(dict[str, Any], kwargs))
    r = _Repairer(building, opts)
    fixed = r.run()
    return ImportResult(building=fixed, report=tuple(r.report))


def merge_reports(*reports: Iterable[ValidationIssue]) -> tuple[ValidationIssue, ...]:
    """The entries of several reports, one after another.

    Parameters
    ----------
    *reports : iterable of ValidationIssue

    Returns
    -------
    tuple of ValidationIssue

    Examples
    --------
    >>> a = ValidationIssue("warning", "w", "first")
    >>> b = ValidationIssue("error", "e", "second")
    >>> [i.code for i in merge_reports([a], (), [b])]
    ['w', 'e']
    """
    return tuple(i for rep in reports for i in rep)
