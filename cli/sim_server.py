"""The organic simulator against a running OIL server, through the client SDK.

:class:`ServerSink` implements the simulator's :class:`oil.sim.organic.BindSink` (``submit``,
``coverage``) with :class:`client.OilClient`:

* ``submit`` posts a bind with its scans inline (``POST /v1/binds``): the simulator's access
  point ids become stable locally administered BSSIDs (``02:`` + a hash of the id), its bands
  frequencies, its step ``t`` a time after ``t0``; each simulated user binds from its own
  device (its own client: device id ``<device_prefix>-<user>``, model = the device model);
* bind ids are generated on the client: ``uuid5(namespace, f"{id_prefix}-{k}")`` for the k-th
  submitted bind, so a seeded run re-run against the same server replays its binds (the
  server answers with the first result) instead of storing them twice. A re-run may not
  walk the same way (the server's coverage, which drives prompting, already holds the first
  run's binds): with ``resume=True`` a bind id the server already holds for a different
  space or interval (409 ``bind-id-reused``) is reported as the stored bind, replayed;
* ``coverage`` reads ``GET /v1/buildings/{b}/floors/{f}/coverage`` (conditional, cached by
  the SDK) and rebuilds the floor's :class:`oil.organic.voronoi.VoronoiFloor` on the space
  centroids the server serves; it is fetched again only after a bind.

``limit`` stops the simulation after that many binds (:class:`EnoughBinds` is raised by
the next ``submit``, nothing more is sent); :func:`run_against_server` catches it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import uuid
from collections.abc import Callable, Mapping
from datetime import UTC, datetime, timedelta
from typing import Any

import numpy as np

from client import Bind, ConflictError, OilClient, Reading, Scan
from oil.organic.voronoi import VoronoiFloor
from oil.sim.organic import BindSink

NAMESPACE = uuid.UUID("0b1d5c1e-0000-4000-8000-00000000051a")
T0 = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)
FREQUENCY = {"2.4": 2437, "5": 5180}


class EnoughBinds(Exception):
    """The sink's ``limit`` was reached (raised by the submit after the last bind)."""


def bssid(ap_id: str) -> str:
    """A stable, locally administered MAC for a simulated access point id."""
    h = hashlib.sha1(ap_id.encode()).digest()[:5]
    return "02:" + ":".join(f"{b:02x}" for b in h)


def sibling(client: OilClient, *, device_id: str, device_model: str) -> OilClient:
    """A client of the same server, token and transport, on another device."""
    c = OilClient(
        base_url=client.base_url,
        token="-",
        transport=client._http._transport,
        device_id=device_id,
        device_model=device_model,
        max_retries=client.max_retries,
    )
    c._http.headers["Authorization"] = client._http.headers["Authorization"]
    return c


class ServerSink(BindSink):
    """Simulated binds into a running OIL server via the SDK (see the module doc)."""

    def __init__(
        self,
        client: OilClient,
        building: str,
        *,
        ap_bands: Mapping[str, str] | None = None,
        id_prefix: str = "sim-0",
        device_prefix: str = "sim",
        t0: datetime = T0,
        step_seconds: float = 60.0,
        scan_seconds: float = 2.0,
        limit: int | None = None,
        resume: bool = False,
        client_for: Callable[[str, str], OilClient] | None = None,
    ) -> None:
        self.client = client
        self.building = building
        self.ap_bands = dict(ap_bands or {})
        self.id_prefix = id_prefix
        self.device_prefix = device_prefix
        self.t0, self.step_seconds, self.scan_seconds = t0, step_seconds, scan_seconds
        self.limit, self.resume = limit, resume
        self._client_for = client_for or (
            lambda user, model: sibling(
                client, device_id=f"{device_prefix}-{user}", device_model=model
            )
        )
        self._clients: dict[str, OilClient] = {}
        self._floors: dict[str, VoronoiFloor] = {}
        self._xy: dict[str, dict[str, tuple[float, float]]] = {}
        self.binds: list[Bind] = []  # the server's answers, in submission order
        self.by_sim_id: dict[str, Bind] = {}  # the simulator's bind id -> the answer
        #: ids answered with a stored bind of an earlier run that differs from this run's
        #: (``resume``): this run's ground truth does not describe them
        self.resumed: set[uuid.UUID] = set()
        self.skipped = 0  # binds whose scans all came back empty (missed scans)

    # -- the BindSink protocol --------------------------------------------------------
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
        if self.limit is not None and len(self.binds) >= self.limit:
            raise EnoughBinds
        start = self.t0 + timedelta(seconds=t * self.step_seconds)
        sdk_scans = [
            Scan(
                start + timedelta(seconds=j * self.scan_seconds),
                tuple(
                    Reading(bssid(a), float(v), FREQUENCY.get(self.ap_bands.get(a, "")))
                    for a, v in sorted(s.items())
                ),
            )
            for j, s in enumerate(scans)
        ]
        sdk_scans = [s for s in sdk_scans if s.readings]
        if not sdk_scans:
            self.skipped += 1
            return
        end = start + timedelta(seconds=max(len(scans) - 1, 1) * self.scan_seconds)
        bid = uuid.uuid5(NAMESPACE, f"{self.id_prefix}-{len(self.binds)}")
        c = self._device(user, device)
        try:
            b = c.submit_bind(
                space, start, end, scans=sdk_scans, bind_id=bid, building=self.building
            )
        except ConflictError as e:
            if not (self.resume and e.code == "bind-id-reused"):
                raise
            b = dataclasses.replace(c.bind(bid), replayed=True)
            self.resumed.add(b.id)
        self.binds.append(b)
        self.by_sim_id[bind_id] = b
        self._floors.clear()  # statuses (and so coverage) may have changed anywhere

    def coverage(self, floor: str) -> VoronoiFloor:
        vf = self._floors.get(floor)
        if vf is None:
            cov = self.client.coverage(self.building, floor).value
            xy = self._centroids(floor)
            names = sorted(cov.site_of)
            state = {"bound": [c.site for c in cov.cells], "site": dict(cov.site_of)}
            vf = VoronoiFloor.from_state(np.asarray([xy[n] for n in names]), names, state)
            self._floors[floor] = vf
        return vf

    # -- helpers ----------------------------------------------------------------------
    def _device(self, user: str, model: str) -> OilClient:
        c = self._clients.get(user)
        if c is None:
            c = self._clients[user] = self._client_for(user, model)
        return c

    def _centroids(self, floor: str) -> dict[str, tuple[float, float]]:
        if floor not in self._xy:
            self._xy[floor] = {s.name: s.centroid for s in self.client.spaces(self.building, floor)}
        return self._xy[floor]

    def final_statuses(self) -> dict[uuid.UUID, str]:
        """Each submitted bind's status now (the filter may have revised earlier answers)."""
        return {b.id: self.client.bind(b.id).status for b in self.binds}

    def close(self) -> None:
        for c in self._clients.values():
            if c is not self.client:
                c.close()
        self._clients.clear()


def run_against_server(
    sim: Any, sink: ServerSink, steps: int, progress: Callable | None = None
) -> list[dict]:
    """``sim.run(sink, steps)`` until ``steps`` or the sink's ``limit``; the simulator's log
    (ground truth per bind; ``sink.by_sim_id`` maps its ``bind_id`` to the server's answer,
    absent for a bind whose scans all came back empty)."""
    with contextlib.suppress(EnoughBinds):
        sim.run(sink, steps, progress=progress)
    return sim.log


def simulate_on_server(
    *,
    server: str,
    token: str,
    building: str,
    admin_token: str | None = None,
    seed: int = 0,
    floors: int = 3,
    rooms_per_side: int = 8,
    n_users: int = 12,
    steps: int = 300,
    p_error: float = 0.1,
    limit: int | None = None,
    transport: Any = None,
    progress: Callable | None = None,
) -> dict:
    """``oil sim organic --server``: the organic simulation against a running server.

    With ``admin_token`` the generated office building (``seed``, ``floors``,
    ``rooms_per_side``) is imported first as ``building``; without, ``building`` must exist
    on the server and its plan is fetched (``GET .../floorplan``) for the simulation's walk
    and RF. Bind ids are ``uuid5`` of ``sim-<building>-<seed>-<k>``: a re-run replays.
    """
    from oil.eval.organic import precision_recall
    from oil.sim.devices import THESIS_DEVICES
    from oil.sim.organic import OrganicSimulation
    from oil.sim.rf import RFModel, place_access_points
    from oil.sim.users import make_users

    user = OilClient(base_url=server, token=token, transport=transport)
    try:
        if admin_token is not None:
            plan = _import_office_building(
                server, admin_token, building, seed, floors, rooms_per_side, transport
            )
        else:
            plan = user.floorplan(building)
        rng = np.random.default_rng(seed)
        rf = RFModel(plan, place_access_points(plan, seed=seed), seed=seed)
        users = make_users(n_users, THESIS_DEVICES, rng, p_error=p_error)
        sim = OrganicSimulation(plan, rf, users, seed=seed)
        sink = ServerSink(
            user,
            building,
            ap_bands=dict(zip(rf.ap_ids, rf.ap_bands, strict=True)),
            id_prefix=f"sim-{building}-{seed}",
            device_prefix=f"sim{seed}",
            limit=limit,
            resume=True,
        )
        try:
            log = run_against_server(sim, sink, steps, progress=progress)
            status = sink.final_statuses()
            sent, err, rej = _filter_outcome(log, sink, status)
            p, r = precision_recall(rej, err)
            cov = {f.name: user.coverage(building, f.name).value.coverage for f in plan.floors}
        finally:
            sink.close()
    finally:
        user.close()
    return {
        "server": server,
        "building": building,
        "binds": len(sink.binds),
        "replayed": sum(b.replayed for b in sink.binds),
        "skipped_empty": sink.skipped,
        "evaluated": len(sent),  # binds this run's ground truth describes (not resumed)
        "erroneous": int(err.sum()),
        "rejected": int(rej.sum()),
        "walked_away": int(sum(x["walked_away"] for x in sent)),
        "precision": p,
        "recall": r,
        "method": "server",
        "coverage": cov,
        "statuses": {
            k: sum(v == k for v in status.values()) for k in ("accepted", "rejected", "pending")
        },
        "users": {k: sum(u.role == k for u in users) for k in ("active", "passive", "localize")},
    }


def _import_office_building(
    server: str,
    admin_token: str,
    building: str,
    seed: int,
    floors: int,
    rooms_per_side: int,
    transport: Any,
) -> Any:
    """The generated office building, imported on the server as ``building``."""
    from oil.floorplan.geojson import dump_geojson
    from oil.sim.building import generate_office_building

    plan = generate_office_building(
        seed, floors=floors, rooms_per_side=rooms_per_side, name=building
    )
    with OilClient(base_url=server, token=admin_token, transport=transport) as admin:
        admin.import_floorplan(building, dump_geojson(plan), format="geojson")
    return plan


def _filter_outcome(
    log: list[dict], sink: ServerSink, status: Mapping[uuid.UUID, str]
) -> tuple[list[dict], np.ndarray, np.ndarray]:
    """The binds this run sent (not resumed ones), whether each was erroneous (ground truth)
    and whether the server rejected it."""
    sent = [
        x
        for x in log
        if x["bind_id"] in sink.by_sim_id and sink.by_sim_id[x["bind_id"]].id not in sink.resumed
    ]
    err = np.array([x["erroneous"] for x in sent], dtype=bool)
    rej = np.array(
        [status[sink.by_sim_id[x["bind_id"]].id] == "rejected" for x in sent], dtype=bool
    )
    return sent, err, rej
