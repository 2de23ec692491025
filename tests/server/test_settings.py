"""One settings object, one error model: what server/ reads and raises."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from server.errors import Conflict, DomainError, InvalidInput, NotFound
from server.problems import domain_status
from server.settings import OrganicSettings, Settings

SERVER = Path(__file__).resolve().parents[2] / "server"


def test_filter_settings_are_read_from_oil_filter_variables(monkeypatch):
    monkeypatch.setenv("OIL_FILTER_METHOD", "thesis")
    monkeypatch.setenv("OIL_FILTER_D_STAR", "9.5")
    monkeypatch.setenv("OIL_FILTER_CACHE", "0")
    monkeypatch.setenv("OIL_DERIVED_STATE", "false")
    s = Settings()
    assert s.organic.method == "thesis" and s.organic.d_star == 9.5
    assert s.organic.cache is False and s.derived_state is False
    monkeypatch.setenv("OIL_FILTER_METHOD", "nonsense")
    with pytest.raises(ValueError, match="method"):
        OrganicSettings()


def test_derived_state_off_means_no_pipeline(settings, app, imported, admin_token, auth):
    from fastapi.testclient import TestClient

    from server.main import create_app

    assert app.state.pipeline is not None  # the default: derived state on
    off = create_app(settings.model_copy(update={"derived_state": False}))
    try:
        assert off.state.pipeline is None
        with TestClient(off) as c:
            r = c.post("/v1/admin/buildings/tiny/reclassify", headers=auth(admin_token))
        assert r.status_code == 409 and r.json()["type"] == "urn:oil:problem:derived-state-off"
    finally:
        off.state.engine.dispose()


def test_domain_errors_map_to_their_status():
    assert [domain_status(e("x")) for e in (NotFound, Conflict, InvalidInput)] == [404, 409, 422]
    assert domain_status(DomainError("x")) == 400
    err = InvalidInput("bad", field="body.space")
    assert err.errors == [{"field": "body.space", "message": "bad", "code": "validation"}]


def _calls(tree: ast.AST) -> set[str]:
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr in ("environ", "getenv", "info"):
            base = node.value
            names.add(f"{getattr(base, 'id', getattr(base, 'attr', '?'))}.{node.attr}")
    return names


def test_no_environment_read_nor_session_info_outside_settings():
    """Every OIL_* variable is read in server/settings.py; no session.info side channel."""
    found = {}
    for path in SERVER.rglob("*.py"):
        if path.name == "settings.py":
            continue
        hits = _calls(ast.parse(path.read_text())) & {"os.environ", "os.getenv", "session.info"}
        if hits:
            found[str(path.relative_to(SERVER))] = sorted(hits)
    assert found == {}


def test_services_import_nothing_from_the_http_layer():
    for pkg in ("services", "organic"):
        for path in (SERVER / pkg).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ImportFrom | ast.Import):
                    mods = (
                        [node.module or ""]
                        if isinstance(node, ast.ImportFrom)
                        else [a.name for a in node.names]
                    )
                    for m in mods:
                        assert not m.startswith(("fastapi", "starlette", "server.api")), (path, m)
                        assert m != "server.problems", path


@pytest.mark.parametrize(
    ("variable", "value", "shown"),
    [
        ("OIL_FILTER_METHOD", "contrasst", "OIL_FILTER_METHOD='contrasst'"),
        ("OIL_MAX_BODY_BYTES", "abc", "OIL_MAX_BODY_BYTES='abc'"),
        ("OIL_REQUEST_TIMEOUT", "-2", "OIL_REQUEST_TIMEOUT='-2'"),
        ("OIL_WORKERS", "0", "OIL_WORKERS='0'"),
        ("OIL_FILTER_D_STAR", "x", "OIL_FILTER_D_STAR='x'"),
        # Accepted before ops22: a NaN margin rejected every bind; an infinite (or
        # overflowing) lease made every cell build raise, an infinite route budget every
        # isolated import a 500; an infinite prior weight served NaN fingerprints.
        ("OIL_FILTER_MARGIN", "nan", "OIL_FILTER_MARGIN='nan'"),
        ("OIL_CELLS_LEASE_SECONDS", "inf", "OIL_CELLS_LEASE_SECONDS='inf'"),
        ("OIL_CELLS_LEASE_SECONDS", "1e12", "OIL_CELLS_LEASE_SECONDS='1e12'"),
        ("OIL_ROUTE_BUILD_SECONDS", "1e400", "OIL_ROUTE_BUILD_SECONDS='1e400'"),
        ("OIL_CELLS_PRIOR_WEIGHT", "inf", "OIL_CELLS_PRIOR_WEIGHT='inf'"),
        ("OIL_MAX_BIND_SECONDS", "inf", "OIL_MAX_BIND_SECONDS='inf'"),
    ],
)
def test_a_bad_setting_is_one_line_naming_the_variable(monkeypatch, variable, value, shown):
    from server.settings import SettingsError, get_settings, load_settings

    monkeypatch.setenv(variable, value)
    with pytest.raises(SettingsError) as err:
        load_settings()
    assert str(err.value).startswith(f"invalid setting {shown}: ")
    assert "\n" not in str(err.value)
    get_settings.cache_clear()
    try:
        with pytest.raises(SettingsError):
            get_settings()  # what `uvicorn server.main:app` builds the app from
    finally:
        get_settings.cache_clear()


@pytest.mark.parametrize(
    ("url", "words"),
    [
        ("nonsense://x", "OIL_DATABASE_URL='nonsense://x': unsupported database 'nonsense'"),
        ("not a url", "OIL_DATABASE_URL='not a url': not a database URL"),
        ("mysql://u:secret@h/x", "OIL_DATABASE_URL='mysql://u:***@h/x': unsupported database"),
        ("postgresql+psycopg2://u:secret@h/x", "no driver 'postgresql+psycopg2'"),
    ],
)
def test_a_bad_database_url_is_one_line_without_its_password(monkeypatch, url, words):
    # These used to pass validation and raise a traceback at the first connection.
    from server.settings import SettingsError, load_settings

    monkeypatch.setenv("OIL_DATABASE_URL", url)
    with pytest.raises(SettingsError) as err:
        load_settings()
    message = str(err.value)
    assert message.startswith("invalid setting ") and words in message, message
    assert "secret" not in message and "\n" not in message
    assert "postgresql+psycopg://USER:PASSWORD@HOST:PORT/NAME" in message
    monkeypatch.setenv("OIL_DATABASE_URL", "postgresql://u:p@127.0.0.1:1/x")  # psycopg 3
    assert load_settings().database_url == "postgresql://u:p@127.0.0.1:1/x"


def test_cell_settings_are_read_from_oil_cells_variables(monkeypatch):
    from server.settings import SettingsError, load_settings

    assert Settings().cells.spacing == 1.5 and Settings().cells.max_age == 8.0  # MallConfig's
    monkeypatch.setenv("OIL_CELLS_BANDWIDTH", "2.5")
    assert Settings().cells.bandwidth == 2.5
    monkeypatch.setenv("OIL_CELLS_SPACING", "0")
    with pytest.raises(SettingsError, match="OIL_CELLS_SPACING"):
        load_settings()


def test_device_clock_bounds_are_read_from_oil_variables(monkeypatch):
    from datetime import UTC, datetime, timedelta

    from server.services.device_clock import TimeBounds
    from server.settings import load_settings

    assert TimeBounds.from_settings(Settings()) == TimeBounds()  # the defaults agree
    monkeypatch.setenv("OIL_MAX_CLOCK_SKEW", "60")
    monkeypatch.setenv("OIL_EARLIEST_TIME", "2020-06-01T00:00:00")  # naive: UTC
    b = TimeBounds.from_settings(Settings())
    assert b.max_skew == timedelta(seconds=60)
    assert b.earliest == datetime(2020, 6, 1, tzinfo=UTC)
    monkeypatch.setenv("OIL_MAX_CLOCK_SKEW", "-1")
    with pytest.raises(ValueError, match="OIL_MAX_CLOCK_SKEW"):
        load_settings()


@given(st.integers(min_value=1, max_value=10**6), st.sampled_from(["s", "m", "h", "d"]))
def test_a_duration_is_its_number_times_its_unit(n, unit):
    from datetime import timedelta

    from server.settings import parse_duration

    seconds = n * {"s": 1, "m": 60, "h": 3600, "d": 86400}[unit]
    if seconds > 36600 * 86400:
        with pytest.raises(ValueError, match="longer"):
            parse_duration(f"{n}{unit}")
    else:
        assert parse_duration(f" {n}{unit.upper()} ") == timedelta(seconds=seconds)


@pytest.mark.parametrize(
    "raw", ["", "90", "d", "1.5d", "-1d", "1w", "90 d", "1d2h", "1" * 16 + "s"]
)
def test_a_bad_duration_names_the_accepted_forms(raw):
    from server.settings import parse_duration

    with pytest.raises(ValueError, match="not a duration"):
        parse_duration(raw)


def test_token_lifetime_and_touch_interval_are_read_from_oil_variables(monkeypatch):
    from datetime import timedelta

    from server.settings import SettingsError, load_settings

    assert (Settings().token_ttl, Settings().token_touch_seconds) == (None, 300.0)
    monkeypatch.setenv("OIL_TOKEN_TTL", "90d")
    monkeypatch.setenv("OIL_TOKEN_TOUCH_SECONDS", "60")
    assert (Settings().token_ttl, Settings().token_touch_seconds) == (timedelta(days=90), 60.0)
    for never in ("never", "none", ""):
        monkeypatch.setenv("OIL_TOKEN_TTL", never)
        assert Settings().token_ttl is None
    monkeypatch.setenv("OIL_TOKEN_TTL", "90x")
    with pytest.raises(SettingsError, match="OIL_TOKEN_TTL='90x': not a duration"):
        load_settings()
