"""The floor-plan model: Building → Floor → Space, with Portals between spaces.

Immutable value objects shared by every layer. Geometry is in metres in a per-building
local frame (x east, y north). Space names are stable and unique within a building: binds,
portals and route-network nodes refer to spaces by name.

Contour convention (thesis §7.1.1-7.1.2): a space's contour is its polygon's exterior ring
without the closing point; edge ``i`` runs from contour point ``i`` to point ``i + 1``
(wrapping). Horizontal portals are positioned on an edge of their *source* space by a
dimensionless parameter in [0, 1]: ``param`` (explicit, door centre) or
``min_param``/``max_param`` (implicit, traversable segment).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
import shapely
from shapely.geometry import Polygon


class SpaceCategory(StrEnum):
    """Space categories of thesis Table 7.1, by expected degree of movement."""

    INACCESSIBLE = "inaccessible"
    ROOM = "room"
    COMMON = "common"
    CORRIDOR = "corridor"
    VERTICAL = "vertical"
    OTHER = "other"

    @property
    def accessible(self) -> bool:
        return self is not SpaceCategory.INACCESSIBLE


class PortalClass(StrEnum):
    HORIZONTAL = "horizontal"
    VERTICAL = "vertical"


class PortalKind(StrEnum):
    EXPLICIT = "explicit"  # a door (horizontal)
    IMPLICIT = "implicit"  # a virtual boundary between subspaces (horizontal)
    STAIR = "stair"  # vertical
    ELEVATOR = "elevator"  # vertical

    @property
    def portal_class(self) -> PortalClass:
        if self in (PortalKind.STAIR, PortalKind.ELEVATOR):
            return PortalClass.VERTICAL
        return PortalClass.HORIZONTAL


class Direction(StrEnum):
    UP = "up"
    DOWN = "down"


@dataclass(frozen=True, slots=True)
class Portal:
    """A directed connection from ``source`` to ``target`` (space names, building-unique).

    Horizontal portals carry their position on the source contour; vertical ones carry a
    direction and, optionally, a position too (e.g. a stair landing on an edge).
    """

    source: str
    target: str
    kind: PortalKind
    direction: Direction | None = None
    edge_index: int | None = None
    param: float | None = None
    min_param: float | None = None
    max_param: float | None = None

    @property
    def portal_class(self) -> PortalClass:
        return self.kind.portal_class

    @property
    def is_vertical(self) -> bool:
        return self.portal_class is PortalClass.VERTICAL


@dataclass(frozen=True, slots=True)
class Space:
    """A physical area (room, corridor, subspace, stairwell...) on one floor.

    ``polygon`` is None for spaces known only by a point (e.g. imported from a WiFi data set).
    ``triangles`` optionally holds a triangulation as indices into the contour points
    (the thesis XML's ``<triangle>`` items).
    """

    name: str
    type_code: str
    category: SpaceCategory
    centroid: tuple[float, float]
    polygon: Polygon | None = None
    triangles: tuple[tuple[int, int, int], ...] = ()

    @property
    def contour(self) -> np.ndarray:
        """Contour points, shape (n, 2), without the closing point; empty if no polygon."""
        if self.polygon is None:
            return np.empty((0, 2))
        return np.asarray(self.polygon.exterior.coords)[:-1, :2]

    def edge(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        pts = self.contour
        return pts[index % len(pts)], pts[(index + 1) % len(pts)]

    def point_on_edge(self, index: int, param: float) -> np.ndarray:
        a, b = self.edge(index)
        return a + (b - a) * float(param)


@dataclass(frozen=True, slots=True)
class Floor:
    """One floor: its spaces and the portals whose source space lies on it."""

    name: str
    level: int
    elevation: float = 0.0
    spaces: tuple[Space, ...] = ()
    portals: tuple[Portal, ...] = ()

    def space(self, name: str) -> Space:
        for s in self.spaces:
            if s.name == name:
                return s
        raise KeyError(name)

    @property
    def space_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.spaces)

    def polygons(self) -> np.ndarray:
        """Array of the spaces' polygons (None where a space has none), for shapely 2 ops."""
        return np.array([s.polygon for s in self.spaces], dtype=object)

    def centroids(self) -> np.ndarray:
        return np.array([s.centroid for s in self.spaces], dtype=float).reshape(-1, 2)


@dataclass(frozen=True, slots=True)
class Building:
    """A building: floors ordered by level. ``metadata`` holds provenance (source format,
    unit conversion, geographic origin of the local frame)."""

    name: str
    floors: tuple[Floor, ...] = ()
    metadata: dict[str, str] = field(default_factory=dict, compare=False, hash=False)

    def floor(self, name: str) -> Floor:
        for f in self.floors:
            if f.name == name:
                return f
        raise KeyError(name)

    def floor_of(self, space_name: str) -> Floor:
        for f in self.floors:
            if space_name in f.space_names:
                return f
        raise KeyError(space_name)

    def spaces(self) -> dict[str, Space]:
        return {s.name: s for f in self.floors for s in f.spaces}

    def portals(self) -> tuple[Portal, ...]:
        return tuple(p for f in self.floors for p in f.portals)


def polygon_area(polygons: np.ndarray) -> np.ndarray:
    """Areas of an array of polygons (0 where None) — a vectorised convenience."""
    out = np.zeros(len(polygons))
    mask = np.array([p is not None for p in polygons], dtype=bool)
    if mask.any():
        out[mask] = shapely.area(polygons[mask].astype(object))
    return out
