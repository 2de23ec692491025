"""Fault injection between the device and the server: a transport that drops requests
(before they reach the server) and responses (after the server committed) at random,
with a fixed seed, over many rounds of binds, scans and position reports made through the
SDK — some while the server is down altogether (the outbox keeps them). Then the server's
state is compared with what the device made: every bind, scan and position report stored
exactly once, none lost, each bind with exactly its scans, and the derived state (bind features and
fingerprints: counts, ``n_scans``, ``n_binds``) equal to a recomputation from the raw
scans. On SQLite and PostgreSQL."""

from __future__ import annotations

import contextlib
import random
import uuid
from collections import Counter
from datetime import UTC, datetime, timedelta

import httpx
import pytest
from sqlalchemy import select

from client import NoResponseError, OilClient, OilDevice, Position, Reading, Scan
from oil.fingerprint.counts import Readings, features_from_readings, sum_counts
from server.models import (
    BindFeatureRow,
    BindRow,
    BindScanRow,
    PositionRow,
    ReadingRow,
    ScanRow,
    SpaceFingerprintRow,
)

T0 = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)
ROOMS = {"1-A": 1, "1-B": 2, "1-C": 3, "2-HALL": 4}  # room -> its access points' prefix
ROUNDS = 36
SEED = 20261216


class Faults(httpx.BaseTransport):
    """The real app's transport, with requests dropped before the app sees them and
    responses dropped after it answered (and committed); ``down``: every request."""

    def __init__(self, inner: httpx.BaseTransport, rng: random.Random, p: float) -> None:
        self.inner, self.rng, self.p = inner, rng, p
        self.down = False
        self.dropped = Counter[str]()

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        if self.down or self.rng.random() < self.p:
            self.dropped["request"] += 1
            raise httpx.ConnectError("dropped before the server", request=request)
        r = self.inner.handle_request(request)
        r.read()
        if self.rng.random() < self.p:
            self.dropped["response"] += 1
            raise httpx.ReadError("dropped after the server answered", request=request)
        return r


def _scans(rng: random.Random, room: str, start: datetime, n: int) -> list[Scan]:
    ap = ROOMS[room]
    return [
        Scan(
            start + timedelta(seconds=10 * i),
            tuple(
                Reading(f"aa:bb:cc:00:{ap:02x}:{k:02x}", round(-50.0 - 8 * k + rng.gauss(0, 2), 1))
                for k in range(3)
            ),
        )
        for i in range(n)
    ]


class Made:
    """What the device made: binds with the device's ids of their scans, and all scans."""

    def __init__(self) -> None:
        self.binds: dict[uuid.UUID, set[uuid.UUID]] = {}
        self.scans: list[uuid.UUID] = []
        self.positions: list[uuid.UUID] = []


def _round(r: int, rng: random.Random, device: OilDevice, made: Made, resend: list) -> None:
    """One round: a bind with inline scans, an upload and a bind over it, an upload alone,
    or a bind straight through the client (its ids kept from the error if it fails)."""
    room = rng.choice(sorted(ROOMS))
    start = T0 + timedelta(minutes=2 * r)
    end = start + timedelta(seconds=50)
    scans = _scans(rng, room, start, rng.randint(2, 5))
    kind = rng.choice(["inline", "upload+bind", "upload", "direct"])
    _report(r, room, device, made)
    if kind == "inline":
        d = device.submit_bind(room, start, end, scans=scans, building="tiny")
        made.binds[d.id] = set(d.scan_ids)
        made.scans += d.scan_ids
    elif kind in ("upload+bind", "upload"):
        up = device.upload_scans(scans)
        made.scans += up.scan_ids
        if kind == "upload+bind":
            made.binds[device.submit_bind(room, start, end, building="tiny").id] = set(up.scan_ids)
    elif kind == "direct":
        body, bid, ids = device.client._bind_body(room, start, end, scans=scans, building="tiny")
        made.binds[bid], made.scans = set(ids), made.scans + list(ids)
        try:
            device.client.submit_bind(
                room, start, end, scans=scans, building="tiny", bind_id=bid, scan_ids=ids
            )
        except NoResponseError as exc:  # the caller sends the same write again later
            assert exc.bind_id == bid and exc.scan_ids == ids
            resend.append((room, start, end, scans, bid, ids))


def _report(r: int, room: str, device: OilDevice, made: Made) -> None:
    """A position report of the round through the device's outbox (it opted in)."""
    now = datetime.now(UTC) - timedelta(seconds=ROUNDS - r)
    pos = Position("tiny", room[0], float(r), 1.0, now, space=room, id=uuid.uuid4())
    d = device.report_positions([pos])
    assert d is not None and d.kind == "positions" and d.state in ("delivered", "queued")
    made.positions.append(pos.id)


def _assert_stored_exactly_once(app, made: Made) -> None:
    with app.state.sessionmaker() as s:
        assert Counter(s.scalars(select(PositionRow.client_uuid))) == Counter(made.positions)
        stored = Counter(s.scalars(select(ScanRow.client_uuid)))
        assert stored == Counter(made.scans)  # none lost, none twice, none without an id
        binds = {u: i for i, u in s.execute(select(BindRow.id, BindRow.client_uuid))}
        assert set(binds) == set(made.binds) and len(binds) == len(made.binds)
        links = s.execute(
            select(BindRow.client_uuid, ScanRow.client_uuid)
            .join(BindScanRow, BindScanRow.bind_id == BindRow.id)
            .join(ScanRow, ScanRow.id == BindScanRow.scan_id)
        ).all()
        got: dict[uuid.UUID, set[uuid.UUID]] = {}
        for b, sc in links:
            got.setdefault(b, set()).add(sc)
        assert got == made.binds


def _assert_derived_state_recomputes(app) -> None:
    """Each bind's stored features from its raw scans; each space's fingerprint the sum
    of its accepted binds' (§2.3.2), a tombstone or nothing where none is accepted."""
    with app.state.sessionmaker() as s:
        per_space: dict[str, list] = {}
        for bind in s.scalars(select(BindRow)):
            rows = s.execute(
                select(BindScanRow.scan_id, ReadingRow.bssid, ReadingRow.rssi)
                .join(ReadingRow, ReadingRow.scan_id == BindScanRow.scan_id)
                .where(BindScanRow.bind_id == bind.id)
            ).all()
            n = len({r[0] for r in rows})
            f = features_from_readings(
                Readings([r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows], n)
            )
            stored = s.get(BindFeatureRow, bind.id)
            assert stored is not None and (stored.n_scans, stored.counts) == (n, f.counts)
            if bind.status == "accepted":
                per_space.setdefault(bind.space_name, []).append(f)
        fps = {fp.space_name: fp for fp in s.scalars(select(SpaceFingerprintRow)) if not fp.removed}
        assert set(fps) == set(per_space)
        for space, feats in per_space.items():
            fp = fps[space]
            assert fp.n_scans == sum(f.n_scans for f in feats), space
            assert fp.n_binds == len(feats), space
            assert fp.aps == sum_counts(f.counts for f in feats), space


@pytest.fixture
def imported(oil_client, admin_token, tiny_building) -> None:
    from oil.floorplan.geojson import dump_geojson

    oil_client(admin_token).import_floorplan("tiny", dump_geojson(tiny_building))


def test_dropped_requests_and_responses_lose_and_duplicate_nothing(
    imported, app_client, user_token, app, tmp_path
):
    rng = random.Random(SEED)
    faults = Faults(app_client._transport, random.Random(SEED + 1), p=0.3)
    c = OilClient(
        base_url="http://testserver",
        token=user_token,
        transport=faults,
        device_id="phone-1",
        backoff=0.001,
        max_backoff=0.004,
        retry_horizon=0.02,
        seed=SEED,
    )
    device = OilDevice(c, cache=tmp_path / "device", delivery_horizon=0.02)
    faults.p = 0.0
    device.enable_position_reports()
    faults.p = 0.3
    made, resend, queued_while_down = Made(), [], 0
    for r in range(ROUNDS):
        faults.down = r % 12 in (8, 9, 10)  # the server down for three rounds in twelve
        _round(r, rng, device, made, resend)
        if faults.down:
            queued_while_down = len(device.pending())
        elif r % 4 == 0:
            with contextlib.suppress(NoResponseError):
                device.coverage("tiny", "1")  # a read: delivers the outbox when it answers
    assert faults.dropped["request"] > 20 and faults.dropped["response"] > 10, faults.dropped
    assert queued_while_down > 0

    faults.down, faults.p = False, 0.0  # the network is back
    device.flush()
    for room, start, end, scans, bid, ids in resend:
        c.submit_bind(room, start, end, scans=scans, building="tiny", bind_id=bid, scan_ids=ids)
    assert device.pending() == []
    assert len(made.binds) > 20 and len(made.scans) > 80 and len(made.positions) == ROUNDS
    _assert_stored_exactly_once(app, made)
    _assert_derived_state_recomputes(app)
