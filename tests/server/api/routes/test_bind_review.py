"""Bind review: GET /v1/admin/binds (filters, keyset pages), PATCH /v1/admin/binds/{id}
(overrides the filter never undoes, fingerprint and coverage rebuilt at once) and
GET /v1/buildings/{b}/floors/{f}/bind-stats."""

from __future__ import annotations

import uuid
from datetime import timedelta

import pytest
from hypothesis import HealthCheck, given
from hypothesis import settings as hsettings
from hypothesis import strategies as st
from sqlalchemy import select

from server.models import SpaceFingerprintRow
from tests.server.conftest import T0, bind_payload, iso
from tests.server.services.test_organic import assert_consistent


@pytest.fixture(autouse=True)
def thesis_filter(monkeypatch):
    """Algorithm 2 as written: hand-checkable (a bind of other APs is rejected)."""
    monkeypatch.setenv("OIL_FILTER_METHOD", "thesis")


GOOD = {1: -50.0, 2: -60.0, 3: -70.0}
BAD = {7: -40.0, 8: -50.0, 9: -60.0}  # heard far away: other APs altogether


def body(space: str, aps: dict[int, float], *, shift: float = 0.0, start=T0, **kw) -> dict:
    return bind_payload(
        space,
        start=start,
        client_id=kw.pop("client_id", f"phone-{uuid.uuid4().hex[:4]}"),
        readings=[
            {f"aa:bb:cc:00:00:{a:02x}": v + shift - i for a, v in aps.items()} for i in range(3)
        ],
        **kw,
    )


@pytest.fixture
def reviewed(imported, post_bind):
    """Floor 1: 1-B and 1-C accepted, 1-A one good (accepted) and one bad (rejected)."""
    ids = {}
    for sp in ("1-B", "1-C"):
        ids[sp] = post_bind(body(sp, GOOD)).json()["id"]
    ids["good"] = post_bind(body("1-A", GOOD, shift=2)).json()["id"]
    bad = post_bind(body("1-A", BAD)).json()
    assert bad["status"] == "rejected", bad
    ids["bad"] = bad["id"]
    return ids


def _list(app_client, auth, token, **params):
    return app_client.get("/v1/admin/binds", params=params, headers=auth(token))


def _patch(app_client, auth, token, bind_id, override):
    return app_client.patch(
        f"/v1/admin/binds/{bind_id}", json={"override": override}, headers=auth(token)
    )


def _fp(app, space):
    with app.state.sessionmaker() as s:
        return s.scalar(select(SpaceFingerprintRow).where(SpaceFingerprintRow.space_name == space))


def test_rows_carry_what_the_review_shows(reviewed, app_client, auth, admin_token):
    r = _list(app_client, auth, admin_token, building="tiny", space="1-A")
    assert r.status_code == 200, r.text
    page = r.json()
    assert page["next_cursor"] is None and page["limit"] == 100
    rows = {x["id"]: x for x in page["items"]}
    assert list(rows) == [reviewed["bad"], reviewed["good"]]  # newest first
    bad = rows[reviewed["bad"]]
    assert (bad["status"], bad["reason"], bad["override"], bad["filter_status"]) == (
        "rejected",
        "eq3.4",
        "auto",
        "rejected",
    )
    assert (bad["building"], bad["floor"], bad["space"], bad["scan_count"]) == (
        "tiny",
        "1",
        "1-A",
        3,
    )
    assert bad["user"].startswith("user") and bad["device_model"] == "Pixel 7"
    assert bad["device"].startswith("phone-") and not bad["orphaned"]
    assert bad["start"] == "2026-01-05T09:00:00Z" and bad["end"] == "2026-01-05T09:01:00Z"


def test_filters(reviewed, post_bind, app_client, auth, admin_token):
    post_bind(body("2-HALL", GOOD, start=T0 + timedelta(hours=2)))
    ids = lambda **p: {x["id"] for x in _list(app_client, auth, admin_token, **p).json()["items"]}  # noqa: E731
    assert ids(status="rejected") == {reviewed["bad"]}
    assert ids(building="tiny", floor="1") == {reviewed[k] for k in ("1-B", "1-C", "good", "bad")}
    assert len(ids(building="tiny", floor="2")) == 1
    assert len(ids(since=iso(T0 + timedelta(hours=1)))) == 1
    assert len(ids(until=iso(T0 + timedelta(hours=1)))) == 4
    assert ids(orphaned="true") == set()
    assert len(ids(orphaned="false")) == 5


@pytest.mark.parametrize(
    ("params", "field", "status"),
    [
        ({"floor": "1"}, "query.floor", 422),
        ({"cursor": "bm90LWEtY3Vyc29y"}, "query.cursor", 422),
        ({"cursor": "!!"}, "query.cursor", 422),
        ({"status": "maybe"}, "query.status", 422),
        ({"limit": "0"}, "query.limit", 422),
        ({"limit": "501"}, "query.limit", 422),
        ({"since": "yesterday"}, "query.since", 422),
        ({"building": "nope"}, "query.building", 404),
        ({"building": "tiny", "floor": "9"}, "query.floor", 404),
        ({"since": iso(T0), "until": iso(T0 - timedelta(seconds=1))}, "query.until", 422),
    ],
)
def test_bad_query_is_a_problem_naming_the_field(
    imported, app_client, auth, admin_token, params, field, status
):
    r = _list(app_client, auth, admin_token, **params)
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["field"] == field


def test_admin_only(imported, app_client, auth, user_token):
    assert _list(app_client, auth, user_token).status_code == 403
    assert app_client.get("/v1/admin/binds").status_code == 401
    r = _patch(app_client, auth, user_token, uuid.uuid4(), "accept")
    assert r.status_code == 403


@pytest.mark.usefixtures("no_derived_hooks")
@hsettings(max_examples=12, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    n=st.integers(0, 13),
    limit=st.integers(1, 5),
    rejected_every=st.integers(2, 4),
)
def test_pages_concatenated_are_the_filtered_set(
    imported, app_client, auth, admin_token, user_token, n, limit, rejected_every
):
    """All pages, joined, are exactly the filtered binds, each once, newest first, while
    new binds arrive between pages (they are newer: never on a later page)."""
    from server.models import BindRow

    app = app_client.app
    with app.state.sessionmaker() as s:  # a clean slate per example
        s.execute(BindRow.__table__.delete())
        s.commit()
    made = []
    for i in range(n):
        r = app_client.post(
            "/v1/binds",
            json=bind_payload("1-A" if i % 2 else "1-B", start=T0 + timedelta(minutes=i)),
            headers=auth(user_token),
        )
        made.append(r.json()["id"])
    with app.state.sessionmaker() as s:  # storage alone: mark some rejected by hand
        for k, u in enumerate(made):
            if k % rejected_every == 0:
                s.execute(
                    BindRow.__table__.update()
                    .where(BindRow.client_uuid == uuid.UUID(u))
                    .values(status="rejected")
                )
        s.commit()
    for params, expect in (
        ({}, made),
        ({"status": "rejected"}, [u for k, u in enumerate(made) if k % rejected_every == 0]),
        ({"space": "1-A"}, [u for k, u in enumerate(made) if k % 2]),
    ):
        got, cursor, pages = [], None, 0
        while True:
            q = {**params, "limit": limit, **({"cursor": cursor} if cursor else {})}
            page = _list(app_client, auth, admin_token, **q).json()
            got += [x["id"] for x in page["items"]]
            pages += 1
            if pages == 1 and not params:  # a bind arriving mid-way: newer than any page
                app_client.post(
                    "/v1/binds",
                    json=bind_payload("1-C", start=T0 - timedelta(days=1)),
                    headers=auth(user_token),
                )
            cursor = page["next_cursor"]
            if cursor is None:
                break
        assert got == list(reversed(expect)), params
        assert len(set(got)) == len(got)
        assert pages == max(1, -(-len(expect) // limit))


def test_override_accept_rebuilds_fingerprint_and_survives_the_filter(
    reviewed, app, app_client, auth, admin_token, post_bind
):
    before = _fp(app, "1-A")
    assert before.n_binds == 1
    r = _patch(app_client, auth, admin_token, reviewed["bad"], "accept")
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["bind"]["status"] == "accepted" and out["bind"]["override"] == "accept"
    assert out["bind"]["filter_status"] == "rejected" and out["bind"]["reason"] == "eq3.4"
    assert out["fingerprints_changed"] == ["1-A"]
    assert out["fingerprint_version"] > before.version
    after = _fp(app, "1-A")
    assert after.n_binds == 2 and after.version == out["fingerprint_version"]
    assert {f"aa:bb:cc:00:00:{a:02x}" for a in BAD} <= set(after.aps)
    # New binds in the space and a building-wide reclassify leave the override alone.
    post_bind(body("1-A", GOOD, shift=1))
    row = _list(app_client, auth, admin_token, space="1-A", status="accepted").json()["items"]
    assert reviewed["bad"] in {x["id"] for x in row}
    r = app_client.post("/v1/admin/buildings/tiny/reclassify", headers=auth(admin_token))
    assert r.status_code == 200
    row = _list(app_client, auth, admin_token, space="1-A", status="accepted").json()["items"]
    assert reviewed["bad"] in {x["id"] for x in row}
    assert_consistent(app)


def test_override_reject_unbinds_the_space_and_updates_coverage(
    imported, app, app_client, auth, admin_token, user_token, post_bind
):
    only = post_bind(body("1-B", GOOD)).json()["id"]
    cov = app_client.get("/v1/buildings/tiny/floors/1/coverage", headers=auth(user_token))
    assert [c["site"] for c in cov.json()["cells"]] == ["1-B"]
    r = _patch(app_client, auth, admin_token, only, "reject")
    assert r.status_code == 200, r.text
    assert r.json()["coverage_changed"] is True and r.json()["bind"]["status"] == "rejected"
    cov2 = app_client.get("/v1/buildings/tiny/floors/1/coverage", headers=auth(user_token))
    assert cov2.json()["cells"] == [] and cov2.json()["version"] > cov.json()["version"]
    assert _fp(app, "1-B").removed
    # Another good bind of 1-B: accepted, but the rejected override stays rejected.
    post_bind(body("1-B", GOOD, shift=1))
    app_client.post("/v1/admin/buildings/tiny/reclassify", headers=auth(admin_token))
    rows = {x["id"]: x for x in _list(app_client, auth, admin_token, space="1-B").json()["items"]}
    assert rows[only]["status"] == "rejected" and rows[only]["override"] == "reject"
    assert_consistent(app)


def test_override_auto_hands_the_bind_back_to_the_filter(
    reviewed, app, app_client, auth, admin_token
):
    _patch(app_client, auth, admin_token, reviewed["bad"], "accept")
    r = _patch(app_client, auth, admin_token, reviewed["bad"], "auto")
    assert r.status_code == 200, r.text
    b = r.json()["bind"]
    assert (b["status"], b["override"], b["filter_status"]) == ("rejected", "auto", "rejected")
    assert _fp(app, "1-A").n_binds == 1
    assert_consistent(app)


def test_override_bad_input(reviewed, app_client, auth, admin_token):
    r = _patch(app_client, auth, admin_token, reviewed["bad"], "maybe")
    assert r.status_code == 422 and r.json()["field"] == "body.override"
    r = _patch(app_client, auth, admin_token, uuid.uuid4(), "accept")
    assert r.status_code == 404 and r.json()["field"] == "path.bind_id"
    r = app_client.patch(
        "/v1/admin/binds/not-a-uuid", json={"override": "accept"}, headers=auth(admin_token)
    )
    assert r.status_code == 422 and r.json()["field"] == "path.bind_id"


@pytest.mark.usefixtures("no_derived_hooks")
def test_override_needs_derived_state(imported, app_client, auth, admin_token, post_bind):
    bid = post_bind(bind_payload("1-A")).json()["id"]
    r = _patch(app_client, auth, admin_token, bid, "accept")
    assert r.status_code == 409 and r.json()["type"] == "urn:oil:problem:derived-state-off"


def test_bind_stats(reviewed, app_client, auth, admin_token, user_token):
    _patch(app_client, auth, admin_token, reviewed["1-C"], "reject")
    r = app_client.get("/v1/buildings/tiny/floors/1/bind-stats", headers=auth(user_token))
    assert r.status_code == 200, r.text
    doc = r.json()
    by = {s["space"]: s for s in doc["spaces"]}
    assert sorted(by) == ["1-A", "1-B", "1-C", "1-CORR", "1-STAIR"]
    assert by["1-A"] == {
        "space": "1-A",
        "accepted": 1,
        "rejected": 1,
        "pending": 0,
        "total": 2,
        "overridden": 0,
        "rejection_ratio": 0.5,
    }
    assert by["1-C"]["rejection_ratio"] == 1.0 and by["1-C"]["overridden"] == 1
    assert by["1-CORR"]["total"] == 0 and by["1-CORR"]["rejection_ratio"] is None
    r = app_client.get("/v1/buildings/tiny/floors/9/bind-stats", headers=auth(user_token))
    assert r.status_code == 404 and r.json()["field"] == "path.floor"


def test_override_of_an_orphaned_bind(reviewed, app, app_client, auth, admin_token, tiny_building):
    from dataclasses import replace

    from tests.server.conftest import import_plan

    f1 = tiny_building.floors[0]
    f1b = replace(
        f1,
        spaces=tuple(s for s in f1.spaces if s.name != "1-A"),
        portals=tuple(p for p in f1.portals if "1-A" not in (p.source, p.target)),
    )
    r = import_plan(
        app_client,
        auth(admin_token),
        "tiny",
        replace(tiny_building, floors=(f1b, tiny_building.floors[1])),
    )
    assert r.status_code == 200, r.text
    orphans = _list(app_client, auth, admin_token, orphaned="true").json()["items"]
    assert {x["id"] for x in orphans} == {reviewed["good"], reviewed["bad"]}
    assert all(x["floor"] is None for x in orphans)
    r = _patch(app_client, auth, admin_token, reviewed["bad"], "accept")
    assert r.status_code == 200, r.text
    b = r.json()["bind"]
    assert (b["status"], b["override"], b["filter_status"], b["orphaned"]) == (
        "accepted",
        "accept",
        "rejected",
        True,
    )
    assert r.json()["fingerprints_changed"] == [] and r.json()["coverage_changed"] is False
    b = _patch(app_client, auth, admin_token, reviewed["bad"], "auto").json()["bind"]
    assert (b["status"], b["override"], b["filter_status"]) == ("rejected", "auto", "rejected")
    assert_consistent(app)
