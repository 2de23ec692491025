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
    """Space categories of thesis Table 7.1, by expected degree of movement.

    Attributes
    ----------
    accessible : bool
        False only for ``INACCESSIBLE`` spaces (no route network, no prompts).

    Examples
    --------
    >>> SpaceCategory("corridor") is SpaceCategory.CORRIDOR
    True
    >>> SpaceCategory.INACCESSIBLE.accessible, SpaceCategory.ROOM.accessible
    (False, True)
    """

    INACCESSIBLE = "inaccessible"
    ROOM = "room"
    COMMON = "common"
    CORRIDOR = "corridor"
    VERTICAL = "vertical"
    OTHER = "other"

    @property
    def accessible(self) -> bool:
        """Whether people walk in spaces of this category."""
        return self is not SpaceCategory.INACCESSIBLE


class PortalClass(StrEnum):
    """Horizontal portals join spaces of one floor; vertical ones join floors.

    Examples
    --------
    >>> PortalClass("vertical") is PortalClass.VERTICAL
    True
    """

    HORIZONTAL = "horizontal"
    VERTICAL = "vertical"


class PortalKind(StrEnum):
    """The kinds of portal of thesis §7.1.2: doors, virtual boundaries, stairs and lifts.

    Attributes
    ----------
    portal_class : PortalClass
        ``VERTICAL`` for stairs and elevators, ``HORIZONTAL`` otherwise.

    Examples
    --------
    >>> PortalKind.STAIR.portal_class.value, PortalKind.IMPLICIT.portal_class.value
    ('vertical', 'horizontal')
    """

    EXPLICIT = "explicit"  # a door (horizontal)
    IMPLICIT = "implicit"  # a virtual boundary between subspaces (horizontal)
    STAIR = "stair"  # vertical
    ELEVATOR = "elevator"  # vertical

    @property
    def portal_class(self) -> PortalClass:
        """Vertical for stairs and elevators, horizontal for doors and implicit boundaries."""
        if self in (PortalKind.STAIR, PortalKind.ELEVATOR):
            return PortalClass.VERTICAL
        return PortalClass.HORIZONTAL


class Direction(StrEnum):
    """The direction of a vertical portal, from its source floor.

    Examples
    --------
    >>> [d.value for d in Direction]
    ['up', 'down']
    """

    UP = "up"
    DOWN = "down"


@dataclass(frozen=True, slots=True)
class Portal:
    """A directed connection from ``source`` to ``target`` (space names, building-unique).

    Horizontal portals carry their position on the source contour; vertical ones carry a
    direction and, optionally, a position too (e.g. a stair landing on an edge).

    Parameters
    ----------
    source, target : str
        The spaces it leads from and to.
    kind : PortalKind
        Door, implicit boundary, stair or elevator.
    direction : Direction, optional
        Up or down, for vertical portals.
    edge_index : int, optional
        The edge of the source contour the portal lies on.
    param : float, optional
        An explicit portal's door centre along that edge, in [0, 1].
    min_param, max_param : float, optional
        An implicit portal's traversable segment along that edge.

    Examples
    --------
    >>> door = Portal("R1", "C", PortalKind.EXPLICIT, edge_index=2, param=0.5)
    >>> door.portal_class.value, door.is_vertical
    ('horizontal', False)
    >>> Portal("S1", "S2", PortalKind.STAIR, Direction.UP).is_vertical
    True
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
        """Horizontal or vertical, from the kind."""
        return self.kind.portal_class

    @property
    def is_vertical(self) -> bool:
        """Whether the portal joins two floors (stair or elevator)."""
        return self.portal_class is PortalClass.VERTICAL


@dataclass(frozen=True, slots=True)
class Space:
    """A physical area (room, corridor, subspace, stairwell...) on one floor.

    Parameters
    ----------
    name : str
        Unique within the building.
    type_code : str
        The source's space-type code ("OFF", "CORR", ...).
    category : SpaceCategory
        Its Table 7.1 category (:func:`oil.floorplan.categories.categorize`).
    centroid : tuple of float
        A representative point, in metres.
    polygon : shapely.Polygon, optional
        The outline; None for spaces known only by a point (e.g. imported from a WiFi
        data set).
    triangles : tuple of (int, int, int), optional
        A triangulation as indices into the contour points (the thesis XML's
        ``<triangle>`` items).

    Examples
    --------
    >>> room = Space("R1", "OFF", SpaceCategory.ROOM, (2.0, 1.5),
    ...              Polygon([(0, 0), (4, 0), (4, 3), (0, 3)]))
    >>> room.contour.tolist()
    [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]]
    >>> room.point_on_edge(1, 0.5).tolist()  # the middle of the east wall
    [4.0, 1.5]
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
        """End points of contour edge ``index`` (wrapping), each of shape (2,)."""
        pts = self.contour
        return pts[index % len(pts)], pts[(index + 1) % len(pts)]

    def point_on_edge(self, index: int, param: float) -> np.ndarray:
        """The point at ``param`` in [0, 1] along contour edge ``index``."""
        a, b = self.edge(index)
        return a + (b - a) * float(param)


@dataclass(frozen=True, slots=True)
class Floor:
    """One floor: its spaces and the portals whose source space lies on it.

    Parameters
    ----------
    name : str
        Unique within the building ("F1", "B1", ...).
    level : int
        Storey index, ordering the floors (0 the ground floor).
    elevation : float, default 0.0
        Height of the floor, in metres.
    spaces : tuple of Space
    portals : tuple of Portal
        The portals whose source space lies on this floor.

    Examples
    --------
    >>> floor = Building.example().floor("F1")
    >>> floor.space_names
    ('C', 'R1', 'R2', 'X')
    >>> floor.space("R1").category.value
    'room'
    >>> floor.centroids()[1].tolist()
    [4.0, 2.5]
    """

    name: str
    level: int
    elevation: float = 0.0
    spaces: tuple[Space, ...] = ()
    portals: tuple[Portal, ...] = ()

    def space(self, name: str) -> Space:
        """The space called ``name``; KeyError if the floor has none."""
        for s in self.spaces:
            if s.name == name:
                return s
        raise KeyError(name)

    @property
    def space_names(self) -> tuple[str, ...]:
        """The spaces' names, in the floor's order."""
        return tuple(s.name for s in self.spaces)

    def polygons(self) -> np.ndarray:
        """Array of the spaces' polygons (None where a space has none), for shapely 2 ops."""
        return np.array([s.polygon for s in self.spaces], dtype=object)

    def centroids(self) -> np.ndarray:
        """The spaces' centroids, shape (n, 2), in the floor's order."""
        return np.array([s.centroid for s in self.spaces], dtype=float).reshape(-1, 2)


@dataclass(frozen=True, slots=True)
class Building:
    """A building: floors ordered by level.

    Parameters
    ----------
    name : str
    floors : tuple of Floor
        Ordered by level.
    metadata : dict of str to str, optional
        Provenance (source format, unit conversion, geographic origin of the local frame);
        not part of equality.

    Examples
    --------
    >>> b = Building.example()
    >>> [f.name for f in b.floors], sorted(b.spaces())
    (['F1'], ['C', 'R1', 'R2', 'X'])
    >>> b.floor_of("R2").name
    'F1'
    >>> sorted({(p.source, p.target) for p in b.portals() if p.source == "R1"})
    [('R1', 'C'), ('R1', 'R2')]
    """

    name: str
    floors: tuple[Floor, ...] = ()
    metadata: dict[str, str] = field(default_factory=dict, compare=False, hash=False)

    def floor(self, name: str) -> Floor:
        """The floor called ``name``; KeyError if there is none."""
        for f in self.floors:
            if f.name == name:
                return f
        raise KeyError(name)

    def floor_of(self, space_name: str) -> Floor:
        """The floor holding the space ``space_name``; KeyError if there is none."""
        for f in self.floors:
            if space_name in f.space_names:
                return f
        raise KeyError(space_name)

    def spaces(self) -> dict[str, Space]:
        """Every space of the building by name."""
        return {s.name: s for f in self.floors for s in f.spaces}

    def portals(self) -> tuple[Portal, ...]:
        """Every portal of the building, floor by floor."""
        return tuple(p for f in self.floors for p in f.portals)

    @classmethod
    def example(cls) -> Building:
        """A one-floor toy plan for examples and tests: a 20 x 2 m corridor ``C`` with two
        rooms south of it (``R1`` an office, ``R2`` a conference room, joined by a door too)
        and a janitor's closet ``X`` north (inaccessible), every door a portal pair.

        Returns
        -------
        Building
            Named "example", one floor "F1" at level 0.

        Examples
        --------
        >>> b = Building.example()
        >>> [(s.name, s.category.value) for s in b.floors[0].spaces]
        [('C', 'corridor'), ('R1', 'room'), ('R2', 'room'), ('X', 'inaccessible')]
        >>> len(b.portals())
        8
        """
        C = SpaceCategory

        def space(name: str, code: str, cat: SpaceCategory, pts: list[tuple[int, int]]) -> Space:
            poly = Polygon(pts)
            return Space(name, code, cat, (poly.centroid.x, poly.centroid.y), poly)

        spaces = (
            space("C", "CORR", C.CORRIDOR, [(0, 5), (20, 5), (20, 7), (0, 7)]),
            space("R1", "OFF", C.ROOM, [(0, 0), (8, 0), (8, 5), (0, 5)]),
            space("R2", "CONF", C.ROOM, [(8, 0), (20, 0), (20, 5), (8, 5)]),
            space("X", "JAN CL", C.INACCESSIBLE, [(5, 7), (8, 7), (8, 10), (5, 10)]),
        )
        # (source, target, source edge, position on it) for both sides of every door
        doors = [
            ("R1", "C", 2, 0.5), ("C", "R1", 0, 0.2),
            ("R2", "C", 2, 0.5), ("C", "R2", 0, 0.7),
            ("X", "C", 0, 0.5), ("C", "X", 2, 0.675),
            ("R1", "R2", 1, 0.5), ("R2", "R1", 3, 0.5),
        ]  # fmt: skip
        portals = tuple(
            Portal(s, t, PortalKind.EXPLICIT, edge_index=e, param=p) for s, t, e, p in doors
        )
        return cls("example", (Floor("F1", 0, 0.0, spaces, portals),))


def polygon_area(polygons: np.ndarray) -> np.ndarray:
    """Areas of an array of polygons (0 where None) — a vectorised convenience.

    Parameters
    ----------
    polygons : ndarray of object
        Shapely polygons or None, e.g. :meth:`Floor.polygons`.

    Returns
    -------
    ndarray of float
        One area per polygon, in square units of the coordinates.

    Examples
    --------
    >>> polygon_area(Building.example().floors[0].polygons()).tolist()
    [40.0, 40.0, 60.0, 9.0]
    """
    out = np.zeros(len(polygons))
    mask = np.array([p is not None for p in polygons], dtype=bool)
    if mask.any():
        out[mask] = shapely.area(polygons[mask].astype(object))
    return out
