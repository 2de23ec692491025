"""Simulated users of an organic deployment: who they are and how they move.

Users walk between rooms along the portal graph (one space per step) and dwell at their
destination. Contributors are ``active`` (on a "bind nearby" prompt they move to the
suggested space with probability 1/2, thesis §3.3.2) or ``passive`` (bind only where they
are); ``localize`` users never bind. A contributor's bind is erroneous with probability
``p_error`` (the claimed space is a wrong room on the same floor, or on another floor with
``error_floor_share``), and with ``p_walk_away`` the user leaves during the bind interval
(the later scans come from a neighbouring space, §3.2 error type 3).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from oil.floorplan.model import Building
from oil.sim.devices import DeviceModel

ROLES = ("active", "passive", "localize")


@dataclass(frozen=True)
class UserProfile:
    """Who one simulated user is: device, role and error behaviour.

    Parameters
    ----------
    id : str
        User name.
    device : DeviceModel
        The device that scans.
    role : {"active", "passive", "localize"}
        Whether the user follows bind prompts, binds only where it is, or never binds.
    p_error : float
        Probability that a bind names a wrong space.
    error_floor_share : float
        Share of the wrong binds that name a space on another floor.
    p_walk_away : float
        Probability that the user leaves the space during a bind.
    dwell_mean : float
        Mean number of steps spent at a destination.

    Examples
    --------
    >>> from oil.sim.devices import DeviceModel
    >>> UserProfile("u0", DeviceModel("toy"), role="active").role
    'active'
    >>> UserProfile("u1", DeviceModel("toy"), role="admin")
    Traceback (most recent call last):
    ...
    ValueError: role must be one of ('active', 'passive', 'localize')
    """

    id: str
    device: DeviceModel
    role: str = "passive"
    p_error: float = 0.0
    error_floor_share: float = 0.3
    p_walk_away: float = 0.0
    dwell_mean: float = 8.0

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ValueError(f"role must be one of {ROLES}")


class SpaceGraph:
    """Accessible spaces of a building and their portal adjacency (both directions).

    Parameters
    ----------
    building : Building
        The floor plan; ``rooms`` are the accessible spaces with at least one portal.

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> g = SpaceGraph(Building.example())
    >>> g.names, sorted(g.adj["C"]), g.path("R1", "C")
    (('C', 'R1', 'R2'), ['R1', 'R2'], ['C'])
    """

    def __init__(self, building: Building) -> None:
        self.building = building
        self.spaces = {
            s.name: s for f in building.floors for s in f.spaces if s.category.accessible
        }
        self.floor_of = {s.name: f for f in building.floors for s in f.spaces}
        self.adj: dict[str, set[str]] = {s: set() for s in self.spaces}
        for p in building.portals():
            if p.source in self.adj and p.target in self.adj:
                self.adj[p.source].add(p.target)
                self.adj[p.target].add(p.source)
        self.names = tuple(self.spaces)
        self.rooms = tuple(s for s in self.names if self.adj[s])

    def path(self, a: str, b: str) -> list[str]:
        """Shortest portal path from a to b (BFS), excluding a; [] if unreachable."""
        prev: dict[str, str] = {a: a}
        q = deque([a])
        while q:
            x = q.popleft()
            if x == b:
                break
            for y in sorted(self.adj[x]):
                if y not in prev:
                    prev[y] = x
                    q.append(y)
        if b not in prev:
            return []
        out: list[str] = []
        while b != a:
            out.append(b)
            b = prev[b]
        return out[::-1]

    def same_floor(self, space: str) -> list[str]:
        f = self.floor_of[space]
        return [s for s in self.rooms if self.floor_of[s] is f]


@dataclass
class Walker:
    """Position and plan of one user.

    Each :meth:`step` moves one space along ``path``, or counts down the ``dwell`` at the
    destination, then picks a new random room to walk to.

    Parameters
    ----------
    user : UserProfile
        Who walks.
    space : str
        The current space.
    path : list of str
        Spaces still to walk through, in order (empty when dwelling).
    dwell : int
        Steps left to stay in the current space.

    Examples
    --------
    >>> import numpy as np
    >>> from oil.floorplan.model import Building
    >>> from oil.sim.devices import DeviceModel
    >>> g = SpaceGraph(Building.example())
    >>> w = Walker(UserProfile("u0", DeviceModel("toy")), "R1", path=["C"])
    >>> w.step(g, np.random.default_rng(0))
    >>> w.space, w.dwelling
    ('C', True)
    """

    user: UserProfile
    space: str
    path: list[str] = field(default_factory=list)
    dwell: int = 0

    @property
    def dwelling(self) -> bool:
        return not self.path

    def step(self, graph: SpaceGraph, rng: np.random.Generator) -> None:
        if self.path:
            self.space = self.path.pop(0)
            if not self.path:
                self.dwell = int(rng.geometric(1.0 / (1.0 + self.user.dwell_mean)))
            return
        if self.dwell > 0:
            self.dwell -= 1
            return
        dest = graph.rooms[rng.integers(len(graph.rooms))]
        self.path = graph.path(self.space, dest)

    def go_to(self, space: str) -> None:
        self.space = space
        self.path = []


def make_users(
    n_users: int,
    devices: dict[str, DeviceModel],
    rng: np.random.Generator,
    share_active: float = 0.3,
    share_passive: float = 0.3,
    p_error: float = 0.1,
    p_walk_away: float = 0.02,
) -> list[UserProfile]:
    """A population: devices drawn uniformly, roles by share (the rest localize only).

    Parameters
    ----------
    n_users : int
        Number of users, named ``u0``, ``u1``, ...
    devices : dict of str to DeviceModel
        Device models to draw from.
    rng : numpy.random.Generator
        Random source.
    share_active, share_passive : float
        Expected shares of active and passive contributors.
    p_error, p_walk_away : float
        Every user's bind error and walk-away probabilities.

    Returns
    -------
    list of UserProfile
        The users.

    Examples
    --------
    >>> import numpy as np
    >>> from oil.sim.devices import THESIS_DEVICES
    >>> users = make_users(5, THESIS_DEVICES, np.random.default_rng(0))
    >>> [u.role for u in users]
    ['localize', 'active', 'active', 'localize', 'localize']
    """
    names = sorted(devices)
    out = []
    for i in range(n_users):
        r = rng.random()
        role = (
            "active"
            if r < share_active
            else "passive"
            if r < share_active + share_passive
            else "localize"
        )
        out.append(
            UserProfile(
                f"u{i}",
                devices[names[rng.integers(len(names))]],
                role,
                p_error,
                p_walk_away=p_walk_away,
            )
        )
    return out
