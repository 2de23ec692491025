"""Organic deployment simulations.

* :func:`simulate_prompting` — Fig. 3-6: coverage against the number of prompts on a grid
  floor, perfect localization, users always bind when prompted (thesis §3.3.2). Policies:
  ``periodic`` (every ``period`` steps), ``inverse_coverage`` (prompt probability per step
  proportional to 1 - coverage), ``voronoi_passive`` and ``voronoi_active`` (Algorithm 1 on
  the Voronoi uncertainty; active users move to a suggested unbound space of the current
  cell with probability 1/2).
* :class:`OrganicSimulation` — users with phones walk an RF-simulated building and
  contribute binds (some erroneous) to a *sink*: in process a :class:`BindStore`; the same
  interface (:class:`BindSink`) can wrap the client SDK to drive a running server.
* :func:`simulated_organic_binds` — correct binds in the UJI stream's layout.
  ``binds_per_space`` gives many binds per room, as in the thesis's 20-day deployment
  (§3.3.3), rather than UJIIndoorLoc's two. With ``held_out="binds"`` each test scan's room
  fingerprint contains its own bind and device model; that share, and with it the
  accuracy, falls as binds per room grow (docs/organic.md, Fig. 3-8 on the simulator).
  ``"fresh"`` draws the test scans from ``test_binds_per_space`` extra binds in every room,
  each from a random device model, from their own random stream: the same test scans for
  any number of training binds, never part of a fingerprint. The training binds are
  identical in both modes.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np

from oil.organic.bind_vector import ApColumns, scans_bind_vector
from oil.organic.prompting import Algorithm1
from oil.organic.voronoi import NO_SITE, VoronoiFloor

if TYPE_CHECKING:
    from oil.eval.organic import OrganicBinds
    from oil.floorplan.model import Building
    from oil.organic.bind_filter import BindFilter
    from oil.sim.devices import DeviceModel
    from oil.sim.rf import RFModel
    from oil.sim.users import UserProfile

POLICIES = ("periodic", "inverse_coverage", "voronoi_passive", "voronoi_active")


def grid_floor(size: int = 100) -> VoronoiFloor:
    """A ``size x size`` grid of unit spaces (Fig. 3-6's artificial floor).

    Parameters
    ----------
    size : int
        Spaces per side.

    Returns
    -------
    VoronoiFloor
        The floor with no bound space yet.

    Examples
    --------
    >>> f = grid_floor(4)
    >>> len(f.names), f.coverage
    (16, 0.0)
    """
    ij = np.stack(np.meshgrid(np.arange(size), np.arange(size), indexing="ij"), -1)
    return VoronoiFloor(ij.reshape(-1, 2).astype(float))


class _Walker:
    """A user walking between random destinations on the grid and dwelling there
    (plain Python ints: this loop is the simulation's hot path)."""

    __slots__ = ("dwell", "dx", "dy", "x", "y")

    def __init__(self, rnd: random.Random, size: int) -> None:
        self.x, self.y = rnd.randrange(size), rnd.randrange(size)
        self.dx, self.dy = rnd.randrange(size), rnd.randrange(size)
        self.dwell = 0

    def step(self, rnd: random.Random, size: int, dwell_mean: float) -> None:
        if self.dwell > 0:
            self.dwell -= 1
            return
        ex, ey = self.dx - self.x, self.dy - self.y
        if ex == 0 and ey == 0:
            self.dx, self.dy = rnd.randrange(size), rnd.randrange(size)
            # geometric number of dwell steps with mean dwell_mean
            self.dwell = int(rnd.expovariate(1.0 / dwell_mean)) if dwell_mean > 0 else 0
            return
        if ey == 0 or (ex != 0 and rnd.random() < 0.5):
            self.x += 1 if ex > 0 else -1
        else:
            self.y += 1 if ey > 0 else -1

    def go_to(self, x: int, y: int) -> None:
        self.x, self.y = x, y
        self.dx, self.dy = x, y


@dataclass
class PromptingResult:
    """Outcome of one :func:`simulate_prompting` run.

    Attributes
    ----------
    policy : str
        The prompting policy.
    coverage : numpy.ndarray
        Share of bound spaces after each prompt.
    prompts_to_target : int or None
        Prompts until coverage reached the target; ``None`` if it never did.
    steps : int
        Simulation steps walked.

    Examples
    --------
    >>> r = simulate_prompting("periodic", size=5, n_users=2, seed=0)
    >>> r.prompts_to_target, r.coverage[:3].tolist()
    (37, [0.04, 0.08, 0.12])
    """

    policy: str
    coverage: np.ndarray  # coverage after prompt k (k = 1..len)
    prompts_to_target: int | None
    steps: int


def _voronoi_prompt(floor: VoronoiFloor, cell: int, algo: Algorithm1) -> bool:
    """Algorithm 1's decision at ``cell`` with perfect localization (the nearest bound
    site); on an empty floor nothing is known and any bind helps."""
    est = int(floor.owner[cell])
    if est == NO_SITE:
        return True

    def n_of(s: int = est) -> int:
        m = floor.members[s]
        return int(np.count_nonzero(~floor.bound[m]))

    return bool(algo.step(est, n_of))


def _move_to_suggestion(floor: VoronoiFloor, cell: int, w: _Walker, size: int) -> int:
    """An active user moves to the suggested unbound space of the cell nearest to them
    (Manhattan on the grid) and binds there; ``cell`` when the cell has none."""
    m = floor.members[int(floor.owner[cell])]
    m = m[~floor.bound[m]]
    if not len(m):
        return cell
    d = np.abs(floor.xy[m, 0] - w.x) + np.abs(floor.xy[m, 1] - w.y)
    target = int(m[np.argmin(d)])
    w.go_to(target // size, target % size)
    return target


def simulate_prompting(
    policy: str,
    size: int = 100,
    n_users: int = 5,
    target: float = 0.8,
    seed: int | np.random.Generator = 0,
    max_prompts: int | None = None,
    period: int = 10,
    inverse_rate: float = 0.1,
    algorithm: Callable[[], Algorithm1] = lambda: Algorithm1(c_s_max=3, c_i_max=10**9, n_star=0),
    p_move: float = 0.5,
    dwell_mean: float = 5.0,
) -> PromptingResult:
    """One Fig. 3-6 run: prompts until coverage reaches ``target`` (or ``max_prompts``).

    Parameters
    ----------
    policy : str
        One of ``POLICIES`` (see the module docstring).
    size, n_users, max_prompts : int
        Side of the :func:`grid_floor`, walking users, most prompts (default 3 per space).
    target, seed : float, int or numpy.random.Generator
        Coverage at which the run stops; the random source.
    period, inverse_rate, algorithm, p_move, dwell_mean
        Steps between ``periodic`` prompts; ``inverse_coverage`` rate at zero coverage;
        each user's :class:`Algorithm1` factory (Voronoi policies); probability that an
        active user moves to a suggestion; mean dwell in steps.

    Returns
    -------
    PromptingResult

    Examples
    --------
    >>> simulate_prompting("voronoi_active", size=5, n_users=2, seed=0).prompts_to_target
    23
    """
    if policy not in POLICIES:
        raise ValueError(f"policy must be one of {POLICIES}, got {policy!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    floor = grid_floor(size)
    n = size * size
    max_prompts = max_prompts or 3 * n
    rnd = random.Random(int(rng.integers(2**62)))
    users = [_Walker(rnd, size) for _ in range(n_users)]
    algos = [algorithm() for _ in range(n_users)]
    coverage: list[float] = []
    n_bound = 0
    step = 0
    target_n = int(np.ceil(target * n))
    hit: int | None = None

    def bind(cell: int) -> None:
        nonlocal n_bound
        if not floor.bound[cell]:
            floor.add_site(cell)
            n_bound += 1

    while len(coverage) < max_prompts and hit is None:
        step += 1
        for u, w in enumerate(users):
            w.step(rnd, size, dwell_mean)
            cell = w.x * size + w.y
            if policy == "periodic":
                prompt = step % period == 0
            elif policy == "inverse_coverage":
                prompt = rnd.random() < inverse_rate * (1.0 - n_bound / n)
            else:
                prompt = _voronoi_prompt(floor, cell, algos[u])
            if not prompt:
                continue
            target_cell = cell
            if policy == "voronoi_active" and floor.bound[cell] and rnd.random() < p_move:
                target_cell = _move_to_suggestion(floor, cell, w, size)
            bind(target_cell)
            coverage.append(n_bound / n)
            if n_bound >= target_n and hit is None:
                hit = len(coverage)
                break
    return PromptingResult(policy, np.array(coverage), hit, step)


def prompting_curves(
    runs: int = 300,
    size: int = 100,
    policies: tuple[str, ...] = POLICIES,
    seed: int = 0,
    target: float = 0.8,
    progress: Callable[[int], object] | None = None,
    **kw: Any,
) -> dict[str, Any]:
    """Fig. 3-6 over ``runs`` runs: mean coverage against prompts and prompts to ``target``.

    Parameters
    ----------
    runs, size : int
        Runs per policy and the grid side.
    policies : tuple of str
        Policies to compare.
    seed : int
        Seed; every policy sees the same per-run seeds.
    target : float
        Coverage to reach.
    progress : callable, optional
        Called with 1 after every run.
    **kw
        Further arguments of :func:`simulate_prompting`.

    Returns
    -------
    dict
        Per policy the mean and std of prompts to target, runs that reached it, mean
        steps and a 50-point mean coverage curve; ``prompts_to_80pct_coverage`` sums up.

    Examples
    --------
    >>> prompting_curves(runs=2, size=5, seed=0)["prompts_to_80pct_coverage"]
    {'periodic': 45.0, 'inverse_coverage': 51.0, 'voronoi_passive': 38.5, 'voronoi_active': 24.5}
    """
    ss = np.random.SeedSequence(seed)
    out: dict[str, Any] = {"runs": runs, "size": size, "target": target, "policies": {}}
    seeds = ss.spawn(runs)
    for pol in policies:
        res = []
        for r in range(runs):
            res.append(
                simulate_prompting(
                    pol, size, target=target, seed=np.random.default_rng(seeds[r]), **kw
                )
            )
            if progress:
                progress(1)
        hits = [x.prompts_to_target for x in res if x.prompts_to_target is not None]
        longest = max(len(x.coverage) for x in res)
        cov = np.vstack(
            [
                np.pad(x.coverage, (0, longest - len(x.coverage)), mode="edge")
                for x in res
                if len(x.coverage)
            ]
        )
        ks = np.unique(np.linspace(1, longest, 50).astype(int))
        out["policies"][pol] = {
            "prompts_to_target_mean": float(np.mean(hits)) if hits else None,
            "prompts_to_target_std": float(np.std(hits)) if hits else None,
            "reached": len(hits),
            "steps_mean": float(np.mean([x.steps for x in res])),
            "curve": {"prompts": ks.tolist(), "coverage": cov.mean(0)[ks - 1].tolist()},
        }
    out["prompts_to_80pct_coverage"] = {
        p: v["prompts_to_target_mean"] for p, v in out["policies"].items()
    }
    return out


# ---------------------------------------------------------------------------------------
# Organic deployment on an RF-simulated building
# ---------------------------------------------------------------------------------------
class BindSink:
    """Where simulated binds go. In process: :class:`InProcessSink`; a client-SDK sink can
    implement the same two methods to drive a running server.

    Examples
    --------
    >>> BindSink().submit(bind_id="b0", space="R1", scans=[], user="u", device="d", t=0.0)
    Traceback (most recent call last):
    ...
    NotImplementedError
    """

    def submit(
        self,
        *,
        bind_id: str,
        space: str,
        scans: list[dict[str, float]],
        user: str,
        device: str,
        t: float,
    ) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def coverage(self, floor: str) -> VoronoiFloor:  # pragma: no cover - interface
        """The floor's current Voronoi diagram (the coverage endpoint)."""
        raise NotImplementedError


class InProcessSink(BindSink):
    """Binds into a :class:`BindStore` (filter included) with Voronoi coverage per floor.

    Parameters
    ----------
    building : Building
        The building whose spaces are bound.
    bind_filter : BindFilter, optional
        The bind filter (default: ``contrast`` with ``radius``).
    radius : float
        Neighbourhood radius (m) of the default filter.

    Examples
    --------
    >>> from oil.sim.building import generate_office_building
    >>> b = generate_office_building(seed=1, floors=1, rooms_per_side=2)
    >>> sink = InProcessSink(b)
    >>> sink.submit(bind_id="b0", space="B1-01", scans=[{"ap1": -50.0, "ap2": -60.0}],
    ...             user="u0", device="toy", t=0.0)
    >>> sink.store.status("b0"), round(sink.coverage("F1").coverage, 3)
    ('accepted', 0.056)
    """

    def __init__(
        self, building: Building, bind_filter: BindFilter | None = None, radius: float = 20.0
    ) -> None:
        from oil.organic.bind_filter import BindFilter
        from oil.organic.bind_store import BindStore, building_neighbours

        self.building = building
        self.filter = bind_filter or BindFilter(method="contrast", radius=radius)
        self.aps = ApColumns()
        self.neighbours = building_neighbours(building, self.filter.radius)
        self._n_aps = 0
        self.store = BindStore(
            self.filter,
            self.neighbours,
            n_aps=256,
            groups=dict.fromkeys(self.neighbours, building.name),
        )
        self.floors = {f.name: VoronoiFloor(f.centroids(), f.space_names) for f in building.floors}
        self.floor_of = {s.name: f.name for f in building.floors for s in f.spaces}
        self.truth: dict[str, str] = {}

    def submit(
        self,
        *,
        bind_id: str,
        space: str,
        scans: list[dict[str, float]],
        user: str,
        device: str,
        t: float,
    ) -> None:
        v = scans_bind_vector(self.aps, scans)
        if len(v) > self.store.n_aps:
            raise ValueError("more than 256 access points: raise InProcessSink n_aps")
        vec = np.full(self.store.n_aps, -100.0)
        vec[: len(v)] = v
        before = self.store.accepted_spaces()
        self.store.add(space, bind_id, vec, user, device)
        after = self.store.accepted_spaces()
        for s in after - before:
            self.floors[self.floor_of[s]].add_site(s)
        for s in before - after:
            self.floors[self.floor_of[s]].remove_site(s)

    def coverage(self, floor: str) -> VoronoiFloor:
        return self.floors[floor]


class OrganicSimulation:
    """Users with devices walk a building, get prompted (Algorithm 1 on the sink's Voronoi
    coverage, perfect localization) and submit binds, some erroneous.

    ``run(sink, steps)`` returns the list of submitted binds with their ground truth.

    Parameters
    ----------
    building : Building
        The building walked.
    rf : RFModel
        Radio model that produces the scans.
    users : list of UserProfile
        The users; each starts in a random room.
    seed : int
        Random seed.
    scans_per_bind : int
        Scans in each bind.
    p_spontaneous : float
        Per step, probability that a dwelling user binds unprompted.

    Examples
    --------
    >>> import numpy as np
    >>> from oil.sim.building import generate_office_building
    >>> b = generate_office_building(seed=1, floors=1, rooms_per_side=2)
    >>> from oil.sim.devices import DeviceModel
    >>> from oil.sim.rf import RFModel, place_access_points
    >>> rf = RFModel(b, place_access_points(b, per_floor=3, seed=0), seed=0)
    >>> from oil.sim.users import make_users
    >>> users = make_users(2, {"toy": DeviceModel("toy")}, np.random.default_rng(0),
    ...                    share_active=1.0, p_error=0.0)
    >>> log = OrganicSimulation(b, rf, users, scans_per_bind=4).run(InProcessSink(b), 10)
    >>> len(log), log[0]["space"], log[0]["erroneous"]
    (3, 'B1-02', False)
    """

    def __init__(
        self,
        building: Building,
        rf: RFModel,
        users: list[UserProfile],
        seed: int = 0,
        scans_per_bind: int = 8,
        p_spontaneous: float = 0.02,
    ) -> None:
        from oil.organic.prompting import Prompter
        from oil.sim.users import SpaceGraph, Walker

        self.building = building
        self.rf = rf
        self.users = users
        self.rng = np.random.default_rng(seed)
        self.graph = SpaceGraph(building)
        self.scans_per_bind = scans_per_bind
        self.p_spontaneous = p_spontaneous
        rooms = self.graph.rooms
        self.walkers = [Walker(u, rooms[self.rng.integers(len(rooms))]) for u in users]
        self.prompters = [Prompter(Algorithm1(c_s_max=2, c_i_max=10**9, n_star=0)) for _ in users]
        self.level = {f.name: f.level for f in building.floors}
        self.log: list[dict[str, Any]] = []

    def _points(self, space: str, n: int, rng: np.random.Generator | None = None) -> np.ndarray:
        """``n`` uniform points in ``space`` (from ``rng``, default the simulation's own)."""
        rng = self.rng if rng is None else rng
        s = self.graph.spaces[space]
        if s.polygon is None:
            return np.repeat(np.array(s.centroid)[None], n, 0)
        x0, y0, x1, y1 = s.polygon.bounds
        import shapely

        pts = np.empty((0, 2))
        while len(pts) < n:
            cand = rng.uniform([x0, y0], [x1, y1], (4 * n, 2))
            pts = np.vstack([pts, cand[shapely.contains_xy(s.polygon, cand[:, 0], cand[:, 1])]])
        return pts[:n]

    def make_scans(
        self, user: UserProfile, space: str, walk_away_to: str | None = None
    ) -> list[dict[str, float]]:
        n = self.scans_per_bind
        spaces = [space] * n
        if walk_away_to is not None:
            spaces[n // 2 :] = [walk_away_to] * (n - n // 2)
        out = []
        for sp in dict.fromkeys(spaces):
            k = spaces.count(sp)
            fl = self.graph.floor_of[sp]
            true = self.rf.scans(self._points(sp, k), fl.level, self.rng)
            obs = user.device.observe(true, self.rf.ap_bands, self.rng)
            ids = self.rf.ap_ids
            for row in obs:
                out.append({ids[j]: float(row[j]) for j in np.flatnonzero(~np.isnan(row))})
        return out

    def _claim(self, user: UserProfile, space: str) -> str:
        if self.rng.random() >= user.p_error:
            return space
        if self.rng.random() < user.error_floor_share and len(self.building.floors) > 1:
            pool = [
                s
                for s in self.graph.rooms
                if self.graph.floor_of[s] is not self.graph.floor_of[space]
            ]
        else:
            pool = [s for s in self.graph.same_floor(space) if s != space]
        return pool[self.rng.integers(len(pool))] if pool else space

    def run(
        self, sink: BindSink, steps: int, progress: Callable[[int], object] | None = None
    ) -> list[dict[str, Any]]:
        for t in range(steps):
            for w, pr in zip(self.walkers, self.prompters, strict=True):
                w.step(self.graph, self.rng)
                u = w.user
                if u.role == "localize":
                    continue
                fl = self.graph.floor_of[w.space]
                vor = sink.coverage(fl.name)
                i = vor.index[w.space]
                est = int(vor.owner[i])
                if est == NO_SITE:
                    # empty floor: nothing to localize against; dwelling users are asked
                    kind: str | None = "bind_here"
                    sugg: tuple[Hashable, ...] = (w.space,)
                    fire = w.dwelling and self.rng.random() < 0.2
                else:
                    prompt = pr.observe(
                        float(t),
                        est,
                        partial(vor.n, est),
                        [vor.names[j] for j in vor.unbound_in_cell(est)],
                    )
                    fire = prompt is not None
                    kind = prompt.kind if prompt else None
                    sugg = prompt.suggestions if prompt else ()
                if not fire and not (w.dwelling and self.rng.random() < self.p_spontaneous):
                    continue
                where = w.space
                if (
                    fire
                    and kind == "bind_nearby"
                    and u.role == "active"
                    and sugg
                    and self.rng.random() < 0.5
                ):
                    near = [str(s) for s in sugg if s in self.graph.adj.get(w.space, ())]
                    if near:
                        where = near[0]
                        w.go_to(where)
                away = None
                if self.rng.random() < u.p_walk_away and self.graph.adj[where]:
                    away = sorted(self.graph.adj[where])[
                        self.rng.integers(len(self.graph.adj[where]))
                    ]
                claimed = self._claim(u, where)
                bid = f"{u.id}-{len(self.log)}"
                sink.submit(
                    bind_id=bid,
                    space=claimed,
                    scans=self.make_scans(u, where, away),
                    user=u.id,
                    device=u.device.name,
                    t=float(t),
                )
                self.log.append(
                    {
                        "bind_id": bid,
                        "space": where,
                        "claimed": claimed,
                        "erroneous": claimed != where,
                        "walked_away": away is not None,
                        "user": u.id,
                        "t": t,
                    }
                )
            if progress:
                progress(1)
        return self.log


HELD_OUT = ("binds", "fresh")


def simulated_organic_binds(
    building: Building,
    rf: RFModel,
    devices: dict[str, DeviceModel],
    n_binds: int = 400,
    scans_per_bind: int = 10,
    seed: int = 0,
    binds_per_space: int | None = None,
    held_out: str = "binds",
    test_binds_per_space: int = 2,
) -> OrganicBinds:
    """Correct binds on a simulated building as OrganicBinds, alternate scans held out.

    Parameters
    ----------
    building, rf, devices : Building, RFModel, dict of str to DeviceModel
        The building, its radio model and the device models to draw from (uniformly).
    n_binds, scans_per_bind, seed, binds_per_space, test_binds_per_space : int
        Binds (or ``binds_per_space`` per room), scans per bind, seed, fresh test binds.
    held_out : {"binds", "fresh"}
        Test scans: odd-ranked scans of the training binds, or of fresh binds per room.

    Returns
    -------
    OrganicBinds

    Examples
    --------
    >>> from oil.sim import building, devices, rf as radio
    >>> b = building.generate_office_building(seed=1, floors=1, rooms_per_side=2)
    >>> rf = radio.RFModel(b, radio.place_access_points(b, per_floor=3, seed=0), seed=0)
    >>> ob = simulated_organic_binds(b, rf, {"toy": devices.DeviceModel("toy")}, 6, 4)
    >>> ob.vectors.shape[0], ob.test_rssi.shape[0]  # 6 binds of 4 scans, half held out
    (6, 12)
    """
    if held_out not in HELD_OUT:
        raise ValueError(f"held_out must be one of {HELD_OUT}, got {held_out!r}")
    if test_binds_per_space < 1:
        raise ValueError(f"test_binds_per_space must be >= 1, got {test_binds_per_space}")
    from oil.eval.organic import OrganicBinds
    from oil.organic.bind_vector import bind_vectors
    from oil.sim.users import SpaceGraph

    rng = np.random.default_rng(seed)
    graph = SpaceGraph(building)
    names = tuple(graph.rooms)
    if binds_per_space is not None:
        if binds_per_space < 1:
            raise ValueError(f"binds_per_space must be >= 1, got {binds_per_space}")
        n_binds = int(binds_per_space) * len(names)
    dev_names = sorted(devices)
    sim = OrganicSimulation(building, rf, [], seed=seed, scans_per_bind=scans_per_bind)
    space = rng.integers(len(names), size=n_binds)
    device = rng.integers(len(dev_names), size=n_binds)
    rssi, bind_of = _scans_of_binds(
        sim, graph, rf, [devices[dev_names[d]] for d in device], names, space, rng
    )
    rank = np.tile(np.arange(scans_per_bind), n_binds)
    train = rank % 2 == 0
    _, vecs = bind_vectors(rssi[train], bind_of[train])
    test_rssi, test_space = rssi[~train], np.repeat(space, scans_per_bind)[~train]
    if held_out == "fresh":
        test_rssi, test_space = _fresh_test_scans(
            sim, graph, rf, devices, names, seed, test_binds_per_space
        )
    return OrganicBinds(
        vectors=vecs,
        space=space,
        user=device.copy(),
        device=device,
        space_names=names,
        space_xy=np.array([graph.spaces[s].centroid for s in names]),
        space_floor=np.array([graph.floor_of[s].level for s in names]),
        space_group=np.zeros(len(names), dtype=int),
        train_rssi=rssi[train],
        train_bind=bind_of[train],
        test_rssi=test_rssi,
        test_space=test_space,
        ap_ids=rf.ap_ids,
    )


def _fresh_test_scans(
    sim: OrganicSimulation,
    graph: Any,
    rf: Any,
    devices: dict[str, Any],
    names: tuple[str, ...],
    seed: int,
    binds_per_space: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Held-out scans of their own: the odd-ranked scans of ``binds_per_space`` binds in
    every room, each from a random device model, from the stream ``[seed, 1]``; (readings,
    room index of each scan)."""
    dev_names = sorted(devices)
    n = sim.scans_per_bind
    t_rng = np.random.default_rng([seed, 1])
    t_space = np.repeat(np.arange(len(names)), binds_per_space)
    t_device = t_rng.integers(len(dev_names), size=len(t_space))
    t_devices = [devices[dev_names[d]] for d in t_device]
    t_rssi, _ = _scans_of_binds(sim, graph, rf, t_devices, names, t_space, t_rng, fresh=True)
    odd = np.tile(np.arange(n), len(t_space)) % 2 == 1
    return t_rssi[odd], np.repeat(t_space, n)[odd]


def _scans_of_binds(
    sim: OrganicSimulation,
    graph: Any,
    rf: Any,
    devices: list[Any],
    names: tuple[str, ...],
    space: np.ndarray,
    rng: np.random.Generator,
    *,
    fresh: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """The scans of one bind per entry of ``space`` (a room index), each taken by its device
    of ``devices``: (scans x APs readings, bind index of each scan). ``fresh`` draws the scan
    points from ``rng`` too (the held-out binds' own stream); otherwise from the simulation's."""
    n = sim.scans_per_bind
    rows, bind_of = [], []
    for b, (sp_i, dev) in enumerate(zip(space, devices, strict=True)):
        sp = names[sp_i]
        pts = sim._points(sp, n, rng) if fresh else sim._points(sp, n)
        true = rf.scans(pts, graph.floor_of[sp].level, rng)
        rows.append(dev.observe(true, rf.ap_bands, rng))
        bind_of.append(np.full(n, b))
    return np.vstack(rows), np.concatenate(bind_of)


def simulate_deployment(
    *,
    seed: int = 0,
    floors: int = 3,
    rooms_per_side: int = 8,
    n_users: int = 12,
    steps: int = 300,
    p_error: float = 0.1,
    method: str = "contrast",
    progress: Callable[[int], object] | None = None,
) -> dict[str, Any]:
    """An organic deployment on a simulated office building, in process (chapter 3).

    ``n_users`` users (the thesis's devices, a share ``p_error`` of their binds erroneous)
    walk and bind for ``steps`` rounds into an :class:`InProcessSink` filtering with
    ``method``. Returns the counts of binds, erroneous, rejected and walked-away binds,
    the filter's precision and recall, the Voronoi coverage per floor and the users per role.

    Parameters
    ----------
    seed : int
        Seed of the building, access points, users and walks.
    floors, rooms_per_side : int
        Size of the generated office building.
    n_users, steps : int
        Users and simulation rounds.
    p_error : float
        Each user's probability of an erroneous bind.
    method : str
        Bind filter method.
    progress : callable, optional
        Called with 1 after every round.

    Returns
    -------
    dict
        ``binds``, ``erroneous``, ``rejected``, ``walked_away``, ``precision``, ``recall``,
        ``method``, ``coverage`` (per floor) and ``users`` (per role).

    Examples
    --------
    >>> r = simulate_deployment(seed=0, floors=1, rooms_per_side=2, n_users=3, steps=20)
    >>> r["binds"], r["users"], round(r["coverage"]["F1"], 3)
    (8, {'active': 2, 'passive': 0, 'localize': 1}, 0.278)
    """
    from oil.eval.organic import precision_recall
    from oil.organic.bind_filter import BindFilter
    from oil.sim.building import generate_office_building
    from oil.sim.devices import THESIS_DEVICES
    from oil.sim.rf import RFModel, place_access_points
    from oil.sim.users import make_users

    rng = np.random.default_rng(seed)
    b = generate_office_building(seed, floors=floors, rooms_per_side=rooms_per_side)
    rf = RFModel(b, place_access_points(b, seed=seed), seed=seed)
    users = make_users(n_users, THESIS_DEVICES, rng, p_error=p_error)
    sim = OrganicSimulation(b, rf, users, seed=seed)
    sink = InProcessSink(b, BindFilter(method=method))
    log = sim.run(sink, steps, progress=progress)
    err = np.array([x["erroneous"] for x in log], dtype=bool)
    rej = np.array([sink.store.status(x["bind_id"]) == "rejected" for x in log], dtype=bool)
    p, r = precision_recall(rej, err)
    return {
        "binds": len(log),
        "erroneous": int(err.sum()),
        "rejected": int(rej.sum()),
        "walked_away": int(sum(x["walked_away"] for x in log)),
        "precision": p,
        "recall": r,
        "method": method,
        "coverage": {f: v.coverage for f, v in sink.floors.items()},
        "users": {k: sum(u.role == k for u in users) for k in ("active", "passive", "localize")},
    }
