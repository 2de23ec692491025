"""Bearer tokens: hashed at rest, 401 without/with a bad token, 403 for non-admins."""

from __future__ import annotations

import pytest
from sqlalchemy import select

from server.auth import authenticate, create_token, hash_token
from server.models import ApiTokenRow

pytestmark = pytest.mark.usefixtures("no_derived_hooks")  # storage alone; see conftest


def test_tokens_are_stored_hashed(session):
    issued = create_token(session, name="alice", role="user")
    stored = session.scalars(select(ApiTokenRow.token_hash)).all()
    assert stored == [hash_token(issued.token)]
    assert issued.token not in stored and len(issued.token) >= 40
    assert authenticate(session, issued.token).name == "alice"
    assert authenticate(session, issued.token + "x") is None


def test_role_mismatch_is_refused(session):
    create_token(session, name="bob", role="user")
    with pytest.raises(ValueError, match="role"):
        create_token(session, name="bob", role="admin")
    assert create_token(session, name="bob", role="user").user_name == "bob"


def test_revoked_token_is_401(app_client, app, make_token, auth):
    token = make_token("user")
    assert app_client.get("/v1/buildings", headers=auth(token)).status_code == 200
    with app.state.sessionmaker() as s:
        row = s.scalar(select(ApiTokenRow).where(ApiTokenRow.token_hash == hash_token(token)))
        row.revoked = True
        s.commit()
    r = app_client.get("/v1/buildings", headers=auth(token))
    assert r.status_code == 401 and r.headers["WWW-Authenticate"].startswith("Bearer")


@pytest.mark.parametrize("header", [None, "Bearer", "Bearer nope", "Basic dXNlcjpwdw=="])
def test_missing_or_bad_credentials_are_401_problems(app_client, header):
    headers = {"Authorization": header} if header else {}
    r = app_client.get("/v1/buildings", headers=headers)
    assert r.status_code == 401
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["status"] == 401


@pytest.mark.parametrize("header", [None, "Bearer", "Bearer nope", "revoked"])
def test_bind_upload_authenticates_in_its_own_session(
    app_client, app, imported, make_bind, make_token, header
):
    """``POST /v1/binds`` looks the token up in its write session (``writer_user_in``):
    the same 401 problems, and a refused upload stores nothing."""
    from server.models import BindRow

    if header == "revoked":
        token = make_token("user")
        with app.state.sessionmaker() as s:
            row = s.scalar(select(ApiTokenRow).where(ApiTokenRow.token_hash == hash_token(token)))
            row.revoked = True
            s.commit()
        header = f"Bearer {token}"
    headers = {"Authorization": header} if header else {}
    r = app_client.post("/v1/binds", json=make_bind(), headers=headers)
    assert r.status_code == 401, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["field"] == "header.Authorization"
    with app.state.sessionmaker() as s:
        assert s.scalar(select(BindRow.id)) is None
    good = app_client.post(
        "/v1/binds", json=make_bind(), headers={"Authorization": f"Bearer {make_token('user')}"}
    )
    assert good.status_code == 201, good.text


@pytest.mark.parametrize("path", ["/v1/binds", "/v1/scans"])
def test_upload_without_a_token_is_401_before_its_body_is_validated(app_client, path):
    """The upload endpoints look a token up inside their one worker-thread hop, but a
    request without one is refused first: it learns nothing about its body."""
    r = app_client.post(path, json={"nonsense": True})
    assert r.status_code == 401, r.text
    assert r.json()["field"] == "header.Authorization"
    assert r.headers["www-authenticate"].startswith("Bearer")


def _admin_operations(app) -> list[tuple[str, str]]:
    """(method, path with example values) of every ``/v1/admin`` operation the app serves."""
    values = {"building": "tiny", "bind_id": "00000000-0000-0000-0000-000000000000"}
    out = []
    for path, ops in app.openapi()["paths"].items():
        if path.startswith("/v1/admin/"):
            for method in ops:
                out.append((method.upper(), path.format(**values)))
    return out


def test_every_admin_endpoint_refuses_user_revoked_and_deleted_tokens(
    app, app_client, make_token, auth
):
    """The admin endpoints, found in the OpenAPI document (a new one is covered too): no
    or an unknown token 401, a user's 403, an admin's revoked token or one of a deleted
    admin 401 — each a problem naming the Authorization header; an admin's passes."""
    from server.auth import revoke_tokens
    from server.models import UserRow

    ops = _admin_operations(app)
    assert {m for m, _ in ops} >= {"GET", "POST", "PATCH"} and len(ops) >= 4
    user, admin = make_token("user"), make_token("admin")
    revoked, deleted = make_token("admin", name="gone-admin"), make_token("admin", name="del")
    with app.state.sessionmaker() as s:
        assert revoke_tokens(s, name="gone-admin") == 1
        s.delete(s.scalar(select(UserRow).where(UserRow.name == "del")))
        s.commit()
    expect = {None: 401, "oil_unknown": 401, user: 403, revoked: 401, deleted: 401}
    for method, path in ops:
        for token, status in expect.items():
            headers = {"Content-Type": "application/json", **(auth(token) if token else {})}
            r = app_client.request(method, path, headers=headers, content=b"{}")
            assert r.status_code == status, (method, path, token == user, r.text)
            assert r.headers["content-type"].startswith("application/problem+json")
            assert r.json()["field"] == "header.Authorization"
        r = app_client.request(
            method, path, headers={"Content-Type": "application/json", **auth(admin)}, content=b"{}"
        )
        assert r.status_code not in (401, 403, 500), (method, path, r.text)


# --------------------------------------------------------------------------- lifetimes


def _row(app, token: str) -> ApiTokenRow:
    with app.state.sessionmaker() as s:
        row = s.scalar(select(ApiTokenRow).where(ApiTokenRow.token_hash == hash_token(token)))
        s.expunge(row)
        return row


def _set(app, token: str, **values) -> None:
    from sqlalchemy import update

    with app.state.sessionmaker() as s:
        s.execute(
            update(ApiTokenRow).where(ApiTokenRow.token_hash == hash_token(token)).values(**values)
        )
        s.commit()


def test_a_new_token_carries_its_public_id_and_only_its_hash_is_stored(session):
    import re

    issued = create_token(session, name="ida", role="user", label=" ward 7 ")
    m = re.fullmatch(r"oil_([a-z0-9]{8})_([A-Za-z0-9_-]{43})", issued.token)
    assert m is not None and m.group(1) == issued.token_id
    row = session.scalar(select(ApiTokenRow))
    assert (row.token_id, row.label, row.expires_at, row.last_used_at) == (
        issued.token_id,
        "ward 7",
        None,
        None,
    )
    stored = [str(v) for v in session.execute(select(ApiTokenRow.__table__)).one()]
    assert not any(m.group(2) in v for v in stored)  # the secret is nowhere in the row
    # the id alone, or the token without its secret, authenticates nothing
    assert authenticate(session, f"oil_{issued.token_id}_") is None
    assert authenticate(session, issued.token_id) is None


def test_expiry_is_checked_against_the_time_of_the_request(session):
    from datetime import timedelta

    from server.auth import check_token
    from server.model_base import utcnow

    now = utcnow()
    issued = create_token(session, name="eva", role="user", expires_in=timedelta(hours=1), now=now)
    assert issued.expires_at == now + timedelta(hours=1)
    before = check_token(session, issued.token, now=now + timedelta(minutes=59))
    assert before.status == "ok" and before.user.name == "eva"
    at = check_token(session, issued.token, now=now + timedelta(hours=1))
    assert at.status == "expired" and at.user is None
    assert authenticate(session, issued.token, now=now + timedelta(days=2)) is None
    assert check_token(session, issued.token + "x").status == "invalid"
    with pytest.raises(ValueError, match="positive"):
        create_token(session, name="eva", role="user", expires_in=timedelta(0))
    with pytest.raises(ValueError, match="label"):
        create_token(session, name="eva", role="user", label="x" * 201)


def test_an_expired_token_is_a_401_token_expired_and_an_unknown_one_tells_nothing(
    app_client, app, make_token, auth
):
    """Expired: ``urn:oil:problem:token-expired`` with RFC 6750's ``invalid_token``;
    unknown and revoked: one and the same answer (which of the two is not told)."""
    from datetime import timedelta

    from server.model_base import utcnow

    expired, revoked = make_token("user"), make_token("user")
    _set(app, expired, expires_at=utcnow() - timedelta(seconds=1))
    _set(app, revoked, revoked=True, expires_at=utcnow() - timedelta(seconds=1))
    r = app_client.get("/v1/buildings", headers=auth(expired))
    assert r.status_code == 401 and r.headers["content-type"].startswith("application/problem")
    body = r.json()
    assert body["type"] == "urn:oil:problem:token-expired"
    assert body["field"] == "header.Authorization" and "expired" in body["detail"]
    assert 'error="invalid_token"' in r.headers["WWW-Authenticate"]
    answers = []
    for token in (revoked, "oil_abcdefgh_" + "x" * 43, "nope"):
        r = app_client.get("/v1/buildings", headers=auth(token))
        answers.append((r.status_code, r.json(), r.headers["WWW-Authenticate"]))
    assert answers[0] == answers[1] == answers[2]
    assert answers[0][1]["type"] == "urn:oil:problem:unauthenticated"
    # a token expiring in the future works
    later = make_token("user")
    _set(app, later, expires_at=utcnow() + timedelta(hours=1))
    assert app_client.get("/v1/buildings", headers=auth(later)).status_code == 200


@pytest.mark.parametrize("path", ["/v1/binds", "/v1/scans"])
def test_an_expired_token_is_refused_on_uploads_before_their_body(
    app_client, app, imported, make_bind, make_token, path
):
    """The write endpoints (their token looked up in their own hop) and the error path
    (a bad body) answer ``token-expired`` too, and store nothing."""
    from datetime import timedelta

    from server.model_base import utcnow
    from server.models import BindRow

    token = make_token("user")
    _set(app, token, expires_at=utcnow() - timedelta(seconds=1))
    headers = {"Authorization": f"Bearer {token}"}
    for body in (make_bind() if path == "/v1/binds" else {"scans": []}, {"nonsense": 1}):
        r = app_client.post(path, json=body, headers=headers)
        assert r.status_code == 401, r.text
        assert r.json()["type"] == "urn:oil:problem:token-expired"
    with app.state.sessionmaker() as s:
        assert s.scalar(select(BindRow.id)) is None


def test_last_use_is_recorded_at_most_once_per_touch_interval(
    app_client, app, make_token, auth, imported, make_bind
):
    """A read records the token's first use (in a thread of its own), a second read within
    the interval writes nothing; once the interval has passed, the next read or upload
    records it again."""
    from datetime import timedelta

    from server.api.deps import wait_for_touches
    from server.model_base import utcnow

    token = make_token("user")
    assert _row(app, token).last_used_at is None
    t0 = utcnow()
    assert app_client.get("/v1/buildings", headers=auth(token)).status_code == 200
    wait_for_touches()
    first = _row(app, token).last_used_at
    assert first is not None and t0 <= first <= utcnow()
    assert app_client.get("/v1/buildings", headers=auth(token)).status_code == 200
    wait_for_touches()
    assert _row(app, token).last_used_at == first  # within 300 s: no write
    old = utcnow() - timedelta(seconds=301)
    _set(app, token, last_used_at=old)
    r = app_client.post("/v1/binds", json=make_bind(), headers=auth(token))
    assert r.status_code == 201, r.text
    assert _row(app, token).last_used_at > old  # the upload's own transaction recorded it
    _set(app, token, last_used_at=old)
    assert app_client.get("/v1/me", headers=auth(token)).status_code == 200
    wait_for_touches()
    assert _row(app, token).last_used_at > old


def test_a_write_endpoint_on_its_own_write_session_does_not_wait_for_the_record(
    app_client, app, make_token, auth, tiny_building
):
    """An admin import holds its write session (SQLite: the writer lock) until the request
    ends; the record of its token's first use, in a thread of its own, waits for that and
    lands, instead of the request waiting for it (a deadlock until the busy timeout)."""
    import time

    from server.api.deps import wait_for_touches
    from tests.server.conftest import import_plan

    token = make_token("admin")
    t0 = time.monotonic()
    assert import_plan(app_client, auth(token), "tiny", tiny_building).status_code == 200
    assert time.monotonic() - t0 < 5  # (the busy timeout is 10 s)
    wait_for_touches()
    assert _row(app, token).last_used_at is not None


def test_touch_is_conditional_so_racing_requests_write_once(session):
    from datetime import timedelta

    from server.auth import check_token, touch_token
    from server.model_base import utcnow

    issued = create_token(session, name="tia", role="user")
    now = utcnow()
    a = check_token(session, issued.token, now=now)
    b = check_token(session, issued.token, now=now + timedelta(seconds=1))
    assert a.touch_due and b.touch_due  # both read "never used"
    assert touch_token(session, a) is True
    assert touch_token(session, b) is False  # the other request's write stands
    session.commit()
    assert session.scalar(select(ApiTokenRow.last_used_at)) == now
    c = check_token(session, issued.token, now=now + timedelta(seconds=299))
    d = check_token(session, issued.token, now=now + timedelta(seconds=300))
    assert (c.touch_due, d.touch_due) == (False, True)
    e = check_token(session, issued.token, now=now + timedelta(seconds=1), touch_seconds=0)
    assert e.touch_due  # 0: every request


def test_list_and_revoke_one_token(session):
    from datetime import timedelta

    from server.auth import list_tokens, revoke_token, revoke_tokens
    from server.model_base import utcnow

    now = utcnow()
    keep = create_token(session, name="zed", role="user", label="phone", now=now)
    gone = create_token(session, name="zed", role="user", expires_in=timedelta(days=1), now=now)
    other = create_token(session, name="amy", role="admin")
    infos = list_tokens(session)
    assert [(i.user_name, i.token_id) for i in infos] == [
        ("amy", other.token_id),
        ("zed", keep.token_id),
        ("zed", gone.token_id),
    ]
    assert [i.token_id for i in list_tokens(session, name="zed")] == [keep.token_id, gone.token_id]
    assert infos[2].expires_at == now + timedelta(days=1) and infos[1].label == "phone"
    assert infos[2].state(now) == "active" and infos[2].state(now + timedelta(days=1)) == "expired"
    with pytest.raises(KeyError):
        list_tokens(session, name="nobody")
    info, was_active = revoke_token(session, token_id=gone.token_id.upper(), now=now)
    assert was_active and info.revoked and info.revoked_at == now and info.state(now) == "revoked"
    assert authenticate(session, gone.token) is None
    assert authenticate(session, keep.token).name == "zed"  # the user's other token lives
    assert revoke_token(session, token_id=gone.token_id)[1] is False  # again: no change
    with pytest.raises(KeyError):
        revoke_token(session, token_id="zzzzzzzz")
    assert revoke_tokens(session, name="zed") == 1
    assert all(i.revoked_at is not None for i in list_tokens(session, name="zed"))


def test_a_background_touch_is_skipped_while_another_is_in_flight(
    app_client, app, make_token, auth
):
    """At most one background record of a token's use per process at a time; a skipped
    token is still due, so its next request records it."""
    from server.api import deps

    token = make_token("user")
    with deps._touching:  # another record in flight (e.g. waiting for SQLite's writer)
        assert app_client.get("/v1/buildings", headers=auth(token)).status_code == 200
    assert _row(app, token).last_used_at is None
    assert app_client.get("/v1/buildings", headers=auth(token)).status_code == 200
    deps.wait_for_touches()
    assert _row(app, token).last_used_at is not None
