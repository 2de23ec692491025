"""The pages load nothing from another origin and hold no inline script or style (what
the CSP would block); Swagger UI at /docs comes from the vendored bundle."""

from __future__ import annotations

import re
from html.parser import HTMLParser

import pytest
from fastapi.testclient import TestClient

from server.main import create_app
from server.settings import Settings
from server.web import STATIC


class _Refs(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.refs: list[str] = []
        self.inline: list[str] = []
        self._in_script = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "style" in a or any(k.startswith("on") for k in a):
            self.inline.append(f"<{tag} {a}>")
        if tag == "style":
            self.inline.append("<style>")
        for key in ("src", "href"):
            if a.get(key) and not a[key].startswith("#"):
                self.refs.append(a[key])
        self._in_script = tag == "script" and "src" not in a

    def handle_data(self, data):
        if self._in_script and data.strip():
            self.inline.append("inline <script>")

    def handle_endtag(self, tag):
        self._in_script = False


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    db = tmp_path_factory.mktemp("web") / "web.db"
    return TestClient(create_app(Settings(database_url=f"sqlite:///{db}", migrate_on_start=False)))


@pytest.mark.parametrize("path", ["/ui/", "/docs"])
def test_page_has_only_local_references_and_no_inline_code(client, path):
    parser = _Refs()
    parser.feed(client.get(path).text)
    assert parser.inline == []
    assert parser.refs, "the page loads its scripts and styles"
    for ref in parser.refs:
        assert not re.match(r"^[a-z]+:|^//", ref), f"{ref} is not on this origin"
        base = "/ui/" if path.startswith("/ui") else "/"
        url = ref if ref.startswith("/") else base + ref
        assert client.get(url).status_code == 200, url


def test_docs_use_the_vendored_swagger_ui(client):
    html = client.get("/docs").text
    assert "/ui/vendor/swagger-ui/swagger-ui-bundle.js" in html
    assert "/ui/docs-init.js" in html
    assert 'data-openapi="/openapi.json"' in html
    assert client.get("/redoc").status_code == 404  # ReDoc would come from a CDN


def test_modules_import_only_relative_paths():
    for js in (STATIC / "js").glob("*.js"):
        for spec in re.findall(r'^import .* from "([^"]+)";', js.read_text(), re.M):
            assert spec.startswith("./"), f"{js.name} imports {spec}"
            assert (js.parent / spec).is_file(), f"{js.name}: {spec} is missing"


def test_static_files_are_package_data():
    import tomllib

    from server.web import __file__ as web_init

    cfg = tomllib.loads((STATIC.parents[2] / "pyproject.toml").read_text())
    globs = cfg["tool"]["setuptools"]["package-data"]["server.web"]
    assert "static/**/*" in globs and "vendor.sha256" in globs
    assert web_init.endswith("__init__.py")
