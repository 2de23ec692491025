"""Scans and derived state: a repeated upload and a second bind over the same scans
change no fingerprint (each scan counted once, in at most one bind)."""

from __future__ import annotations

import uuid
from datetime import timedelta

from sqlalchemy import select

from server.models import SpaceFingerprintRow
from tests.server.conftest import T0, bind_payload, scan_payload


def _upload(app_client, headers, scans):
    r = app_client.post(
        "/v1/scans",
        json={"device": {"client_id": "phone-1", "model": "Pixel 7"}, "scans": scans},
        headers=headers,
    )
    assert r.status_code == 201, r.text
    return r


def _fingerprints(app) -> dict[str, tuple[int, int]]:
    with app.state.sessionmaker() as s:
        rows = s.scalars(select(SpaceFingerprintRow).where(SpaceFingerprintRow.removed.is_(False)))
        return {r.space_name: (r.n_scans, r.n_binds) for r in rows}


def test_a_batch_uploaded_twice_counts_once_in_the_fingerprint(
    imported, app_client, user_token, auth, app
):
    scans = [
        {**scan_payload(T0 + timedelta(seconds=10 * i)), "id": str(uuid.uuid4())} for i in range(3)
    ]
    _upload(app_client, auth(user_token), scans)
    assert _upload(app_client, auth(user_token), scans).json()["replayed"] == 3
    r = app_client.post(
        "/v1/binds", json=bind_payload("1-A", seconds=30, scans=None), headers=auth(user_token)
    )
    assert r.status_code == 201 and r.json()["scan_count"] == 3, r.text
    assert r.json()["status"] == "accepted"
    assert _fingerprints(app) == {"1-A": (3, 1)}


def test_scans_of_an_accepted_bind_back_no_second_bind(imported, app_client, user_token, auth, app):
    _upload(
        app_client,
        auth(user_token),
        [scan_payload(T0 + timedelta(seconds=5 * i)) for i in range(3)],
    )
    first = bind_payload("1-A", seconds=10, scans=None)
    assert app_client.post("/v1/binds", json=first, headers=auth(user_token)).status_code == 201
    second = bind_payload("1-B", seconds=10, scans=None)
    r = app_client.post("/v1/binds", json=second, headers=auth(user_token))
    assert r.status_code == 409 and r.json()["type"].endswith("scans-already-bound"), r.text
    assert _fingerprints(app) == {"1-A": (3, 1)}
