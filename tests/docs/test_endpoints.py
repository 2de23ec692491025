"""Every endpoint the documents name (``GET /v1/buildings/{b}``, ``POST /v1/binds``, ...)
is one the app serves with that method: the routes of every router in
``server/api/routes/`` (those left out of the OpenAPI document, such as ``/metrics``,
included) and the app's own (``/docs``, ``/ui``); and the query parameters written after
one (``GET /v1/fingerprints?building=B[&floor=F]``) are parameters of that operation."""

from __future__ import annotations

import importlib
import pkgutil
import re
from collections.abc import Iterator
from pathlib import Path

import pytest

import server.api.routes as routes_pkg
from tests.docs import doc_text

ROOT = Path(__file__).resolve().parents[2]
DOCS = sorted([ROOT / "README.md", ROOT / "CONTRIBUTING.md", *(ROOT / "docs").glob("*.md")])
ENDPOINT = re.compile(r"\b(GET|POST|PUT|DELETE|PATCH|HEAD) (/[\w/{}.-]*\w[}/]?)")
QUERY = re.compile(r"\b(GET|POST|PUT|DELETE|PATCH) (/[\w/{}.-]+)\?([^\s`|)]+)")


def _norm(path: str) -> str:
    """A path with its parameters unnamed: ``/v1/binds/{id}`` == ``/v1/binds/{bind_id}``."""
    return re.sub(r"\{[^}]*\}", "{}", path.rstrip("/")) or "/"


def _served(app_paths: set[tuple[str, str]]) -> set[tuple[str, str]]:
    out = set(app_paths)
    for info in pkgutil.iter_modules(routes_pkg.__path__):
        module = importlib.import_module(f"{routes_pkg.__name__}.{info.name}")
        router = getattr(module, "router", None)
        for route in getattr(router, "routes", []):
            out |= {(m, _norm(route.path)) for m in getattr(route, "methods", ())}
    return out | {("HEAD", p) for m, p in out if m == "GET"}


@pytest.fixture(scope="module")
def spec(tmp_path_factory) -> Iterator[dict]:
    from server.main import create_app
    from server.settings import Settings

    url = f"sqlite:///{tmp_path_factory.mktemp('db') / 'oil.db'}"
    app = create_app(Settings(database_url=url))
    yield app.openapi()
    app.state.engine.dispose()


@pytest.fixture(scope="module")
def served(spec) -> set[tuple[str, str]]:
    own = {(m.upper(), _norm(p)) for p, ops in spec["paths"].items() for m in ops}
    own |= {("GET", "/docs"), ("GET", "/ui"), ("GET", "/openapi.json")}
    return _served(own)


def _unserved(text: str, served: set[tuple[str, str]]) -> list[str]:
    return [
        f"{m} {p}" for m, p in ENDPOINT.findall(text) if (m, _norm(p.split("?")[0])) not in served
    ]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_endpoint_named_is_served(doc: Path, served) -> None:
    missing = _unserved(doc_text(doc), served)
    assert not missing, "\n".join(missing)


def _unknown_parameters(text: str, spec: dict) -> list[str]:
    """``METHOD /path?a=1&b[&c]`` whose operation has no query parameter a, b or c."""
    ops = {
        (m.upper(), _norm(p)): {x["name"] for x in op.get("parameters", []) if x["in"] == "query"}
        for p, item in spec["paths"].items()
        for m, op in item.items()
    }
    out = []
    for method, path, query in QUERY.findall(text):
        known = ops.get((method, _norm(path)), set())
        out += [
            f"{method} {path}?{name}"
            for name in re.findall(r"(?:^|[?&\[])(\w+)", query)
            if name not in known
        ]
    return out


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_query_parameter_named_is_one_of_its_operation(doc: Path, spec) -> None:
    unknown = _unknown_parameters(doc_text(doc), spec)
    assert not unknown, "\n".join(unknown)


def test_the_check_catches_a_wrong_parameter(spec):
    text = "`GET /v1/fingerprints?building=B[&floor=F][&sinse=V]`, `GET /v1/admin/binds?status&x`"
    assert _unknown_parameters(text, spec) == [
        "GET /v1/fingerprints?sinse",
        "GET /v1/admin/binds?x",
    ]


def test_the_check_catches_a_wrong_method_and_a_wrong_path(served):
    text = "`POST /v1/binds` and `GET /v1/binds/{id}`; `GET /v1/bindz`, `DELETE /v1/binds`."
    assert _unserved(text, served) == ["GET /v1/bindz", "DELETE /v1/binds"]
