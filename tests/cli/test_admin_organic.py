"""``oil admin reclassify``: re-runs the filter over a building, dry run stores nothing."""

from __future__ import annotations

import json

from click.testing import CliRunner
from sqlalchemy import select

from cli.main import cli
from server.models import BindRow
from tests.server import conftest as _server_fixtures
from tests.server.services.test_organic import (
    BAD,
    GOOD,
    body,
    thesis_filter,  # noqa: F401 - autouse fixture
)

imported = _server_fixtures.imported
post_bind = _server_fixtures.post_bind


def test_reclassify_command(imported, post_bind, app, migrated_url, tmp_path, db_backend):
    for sp in ("1-B", "1-C", "1-A"):
        post_bind(body(sp, GOOD))
    bad = post_bind(body("1-A", BAD)).json()["id"]
    # Tamper: accept the wrong bind behind the filter's back; reclassify repairs it.
    with app.state.sessionmaker() as s:
        for b in s.scalars(select(BindRow)):
            if str(b.client_uuid) == bad:
                b.status = "accepted"
        s.commit()
    runner = CliRunner()
    out_json = tmp_path / "r.json"
    r = runner.invoke(
        cli,
        [
            "admin",
            "reclassify",
            "tiny",
            "--database-url",
            migrated_url,
            "--dry-run",
            "--json",
            str(out_json),
        ],
    )
    assert r.exit_code == 0, r.output
    assert "1 status changes" in r.output and "dry run" in r.output
    assert json.loads(out_json.read_text())["statuses"] == {"accepted": 3, "rejected": 1}
    with app.state.sessionmaker() as s:
        assert "rejected" not in {b.status for b in s.scalars(select(BindRow))}
    r = runner.invoke(cli, ["admin", "reclassify", "tiny", "--database-url", migrated_url])
    assert r.exit_code == 0 and "1 status changes" in r.output
    with app.state.sessionmaker() as s:
        st = {str(b.client_uuid): b.status for b in s.scalars(select(BindRow))}
    assert st[bad] == "rejected"
    r = runner.invoke(cli, ["admin", "reclassify", "nope", "--database-url", migrated_url])
    assert r.exit_code != 0 and "unknown building" in r.output and "Traceback" not in r.output


def test_reclassify_help_names_the_servers_default_method():
    from cli.admin_organic import DEFAULT_METHOD
    from server.settings import OrganicSettings

    assert OrganicSettings.model_fields["method"].default == DEFAULT_METHOD == "contrast"
    out = CliRunner().invoke(cli, ["admin", "reclassify", "--help"])
    assert out.exit_code == 0
    text = " ".join(out.output.split())
    assert "else contrast" in text and "else thesis" not in text
