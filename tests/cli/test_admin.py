"""``oil admin create-token --expires-in --label``, ``list-tokens``, ``revoke-token``: on
both back ends, against the real app; errors are one line, never a traceback, and no
command ever prints a secret except create-token's one token."""

from __future__ import annotations

import json
import re
from datetime import UTC, datetime, timedelta

import pytest
from click.testing import CliRunner

from cli.main import cli
from server.api.deps import wait_for_touches


def _create(url: str, *args: str) -> tuple[str, str]:
    """(clear token, stderr) of a create-token run."""
    r = CliRunner().invoke(cli, ["admin", "create-token", *args, "--database-url", url])
    assert r.exit_code == 0, r.output
    return r.stdout.strip().splitlines()[-1], r.stderr


def test_create_list_and_revoke_one_token(migrated_url, app_client):
    runner = CliRunner()
    db = ["--database-url", migrated_url]
    t0 = datetime.now(UTC)
    short, said = _create(
        migrated_url, "--role", "user", "--name", "nia", "--expires-in", "90d", "--label", "ward 7"
    )
    token_id = short.split("_")[1]
    assert f"token {token_id} for 'nia' (expires 20" in said and short not in said
    forever, said = _create(migrated_url, "--role", "user", "--name", "nia")
    assert "never expires" in said
    admin, _ = _create(migrated_url, "--role", "admin", "--name", "root")
    for token in (short, forever):
        r = app_client.get("/v1/me", headers={"Authorization": f"Bearer {token}"})
        assert r.status_code == 200
    wait_for_touches()
    r = runner.invoke(cli, ["admin", "list-tokens", "--json", *db])
    assert r.exit_code == 0, r.output
    listed = json.loads(r.stdout)
    assert [(t["user"], t["role"], t["state"]) for t in listed] == [
        ("nia", "user", "active"),
        ("nia", "user", "active"),
        ("root", "admin", "active"),
    ]
    first = listed[0]
    assert first["id"] == token_id and first["label"] == "ward 7"
    expires = datetime.fromisoformat(first["expires_at"])
    assert abs(expires - (t0 + timedelta(days=90))) < timedelta(minutes=1)
    assert first["last_used_at"] is not None  # GET /v1/me recorded it
    assert listed[1]["expires_at"] is None and listed[2]["last_used_at"] is None
    table = runner.invoke(cli, ["admin", "list-tokens", "--name", "nia", *db]).stdout
    assert table.splitlines()[0].split() == [
        "id",
        "user",
        "role",
        "state",
        "created",
        "expires",
        "last",
        "used",
        "label",
    ]
    assert len(table.splitlines()) == 3 and "ward 7" in table and "root" not in table
    for secret in (short, forever, admin):  # no listing shows a secret
        assert secret.split("_", 2)[2] not in r.stdout + table
    r = runner.invoke(cli, ["admin", "revoke-token", token_id.upper(), *db])
    assert r.exit_code == 0 and r.output == f"revoked token {token_id} of 'nia'\n"
    assert app_client.get("/v1/me", headers={"Authorization": f"Bearer {short}"}).status_code == 401
    assert (
        app_client.get("/v1/me", headers={"Authorization": f"Bearer {forever}"}).status_code == 200
    )
    r = runner.invoke(cli, ["admin", "revoke-token", token_id, *db])
    assert r.exit_code == 0 and "revoked already" in r.output
    r = runner.invoke(cli, ["admin", "list-tokens", "--json", "--name", "nia", *db])
    states = [
        (t["id"] == token_id, t["state"], t["revoked_at"] is None) for t in json.loads(r.stdout)
    ]
    assert states == [(True, "revoked", False), (False, "active", True)]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["create-token", "--role", "user", "--name", "u", "--expires-in", "90"], "not a duration"),
        (["create-token", "--role", "user", "--name", "u", "--expires-in", "0d"], "zero"),
        (["create-token", "--role", "user", "--name", "u", "--expires-in", "9y"], "unit s, m, h"),
        (["create-token", "--role", "user", "--name", "u", "--expires-in", "99999999d"], "longer"),
        (["create-token", "--role", "user", "--name", "u", "--label", "x" * 201], "label"),
        (["revoke-token", "zzzzzzzz"], "no token with id 'zzzzzzzz'"),
        (["revoke-token", "oil_abcdefgh_secret"], "not the token itself"),
        (["list-tokens", "--name", "nobody"], "no user 'nobody'"),
    ],
)
def test_bad_input_is_a_one_line_click_error(migrated_url, args, message):
    r = CliRunner().invoke(cli, ["admin", *args, "--database-url", migrated_url])
    assert r.exit_code in (1, 2) and isinstance(r.exception, SystemExit), r.output
    assert message in r.output and "Traceback" not in r.output


@pytest.mark.parametrize("db_backend", ["sqlite"], indirect=True)
def test_commands_on_stored_tokens_refuse_a_missing_sqlite_file(tmp_path, db_backend):
    url = f"sqlite:///{tmp_path / 'nope' / 'oil.db'}"
    for args in (["list-tokens"], ["revoke-token", "abcdefgh"]):
        r = CliRunner().invoke(cli, ["admin", *args, "--database-url", url])
        assert r.exit_code == 1 and r.output.startswith("Error: no database at "), r.output
    assert not (tmp_path / "nope").exists()


def test_the_server_default_lifetime_applies_unless_expires_in_says_otherwise(
    migrated_url, monkeypatch
):
    monkeypatch.setenv("OIL_TOKEN_TTL", "12h")
    t0 = datetime.now(UTC)
    _, said = _create(migrated_url, "--role", "user", "--name", "ttl")
    (until,) = re.findall(r"expires (\S+);", said)
    assert abs(datetime.fromisoformat(until) - (t0 + timedelta(hours=12))) < timedelta(minutes=1)
    _, said = _create(migrated_url, "--role", "user", "--name", "ttl", "--expires-in", "never")
    assert "never expires" in said
    monkeypatch.setenv("OIL_TOKEN_TTL", "soon")
    r = CliRunner().invoke(
        cli,
        ["admin", "create-token", "--role", "user", "--name", "x", "--database-url", migrated_url],
    )
    assert r.exit_code == 1 and "OIL_TOKEN_TTL" in r.output and "Traceback" not in r.output
