"""Security headers: CSP (no unsafe-inline) on the pages, nosniff everywhere; the API keeps
its own responses."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from server.main import create_app
from server.settings import Settings
from server.web.headers import CSP, is_page


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    db = tmp_path_factory.mktemp("web") / "web.db"
    app = create_app(Settings(database_url=f"sqlite:///{db}", migrate_on_start=False))
    return TestClient(app)  # no lifespan: the static pages never touch the database


def test_csp_allows_only_this_origin_and_no_inline_code():
    directives = dict(d.strip().split(" ", 1) for d in CSP.split(";"))
    assert directives["default-src"] == "'self'"
    assert directives["script-src"] == "'self'"
    assert directives["style-src"] == "'self'"
    assert "unsafe-inline" not in CSP and "unsafe-eval" not in CSP
    assert directives["frame-ancestors"] == "'none'"


@pytest.mark.parametrize(
    "path", ["/ui/", "/ui/js/app.js", "/ui/vendor/leaflet/leaflet.js", "/docs", "/ui/app.css"]
)
def test_pages_carry_csp_and_nosniff(client, path):
    r = client.get(path)
    assert r.status_code == 200
    assert r.headers["content-security-policy"] == CSP
    assert r.headers["x-content-type-options"] == "nosniff"
    assert r.headers["referrer-policy"] == "no-referrer"


def test_api_responses_get_nosniff_but_keep_their_body(client):
    r = client.get("/openapi.json")
    assert r.status_code == 200 and r.json()["info"]["title"] == "OIL"
    assert r.headers["x-content-type-options"] == "nosniff"
    assert "content-security-policy" not in r.headers
    r = client.get("/v1/buildings")
    assert r.status_code == 401 and r.headers["content-type"] == "application/problem+json"
    assert r.headers["x-content-type-options"] == "nosniff"


def test_ui_without_slash_redirects_to_the_index(client):
    r = client.get("/ui", follow_redirects=False)
    assert r.status_code == 307 and r.headers["location"] == "/ui/"


@pytest.mark.parametrize(
    ("path", "page"),
    [("/ui", True), ("/ui/x.js", True), ("/docs", True), ("/uix", False), ("/v1/me", False)],
)
def test_is_page(path, page):
    assert is_page(path) is page
