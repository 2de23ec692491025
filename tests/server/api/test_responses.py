"""The OpenAPI document states the contract: every error a Problem, every answer a
schema, human summaries, one name per path parameter (server/api/responses.py)."""

from __future__ import annotations

import re

import pytest

PROBLEM = {"$ref": "#/components/schemas/Problem"}


@pytest.fixture(scope="module")
def the_app(tmp_path_factory):
    from server.main import create_app
    from server.settings import Settings

    url = f"sqlite:///{tmp_path_factory.mktemp('openapi') / 'oil.db'}"
    return create_app(Settings(database_url=url, migrate_on_start=False))


@pytest.fixture(scope="module")
def doc(the_app):
    return the_app.openapi()


def _operations(doc):
    for path, item in doc["paths"].items():
        for method, op in item.items():
            yield method.upper(), path, op


def test_every_error_response_is_a_problem_document(doc):
    for method, path, op in _operations(doc):
        for status, response in op["responses"].items():
            if status[0] in "45":
                assert response["content"] == {"application/problem+json": {"schema": PROBLEM}}, (
                    method,
                    path,
                    status,
                )
                assert response["description"], (method, path, status)
    schemas = doc["components"]["schemas"]
    assert "HTTPValidationError" not in schemas and "ValidationError" not in schemas
    assert {"type", "title", "status", "detail", "field", "errors"} <= set(
        schemas["Problem"]["properties"]
    )
    assert schemas["Problem"]["examples"][0]["status"] == 422


def test_every_success_response_has_a_schema(doc):
    for method, path, op in _operations(doc):
        ok = [s for s in op["responses"] if s.startswith("2")]
        assert ok, (method, path)
        for status in ok:
            content = op["responses"][status]["content"]
            assert all(c.get("schema") not in (None, {}) for c in content.values()), (
                method,
                path,
                content,
            )


def test_summaries_are_written_not_generated(doc):
    # FastAPI's own summary is the function's name title-cased ("Post Bind"); the
    # function's name is the operationId without its path and method.
    for method, path, op in _operations(doc):
        tail = "_" + re.sub(r"\W", "_", path).lstrip("_") + "_" + method.lower()
        name = op["operationId"].removesuffix(tail).rstrip("_")
        assert op.get("summary"), (method, path)
        assert op["summary"] != name.replace("_", " ").title(), (method, path, op["summary"])
        assert op.get("description"), (method, path)


def test_errors_are_declared_where_they_can_happen(doc):
    for method, path, op in _operations(doc):
        statuses = set(op["responses"])
        if op.get("security"):  # a bearer token is needed: 401 is possible
            assert "401" in statuses, (method, path)
        if path.startswith("/v1/admin/"):
            assert "403" in statuses, (method, path)
        assert {"422", "503"} <= statuses, (method, path)
        if "{" in path:
            assert "404" in statuses or method == "POST", (method, path)
    binds = doc["paths"]["/v1/binds"]["post"]["responses"]
    assert {"201", "401", "404", "409", "413", "415", "422"} <= set(binds)


def test_the_token_is_needed_everywhere_but_health(doc):
    for method, path, op in _operations(doc):
        assert bool(op.get("security")) is path.startswith("/v1/"), (method, path)


def test_path_parameters_have_one_name(doc):
    names = {n for path in doc["paths"] for n in re.findall(r"{(\w+)}", path)}
    assert names == {"building", "floor", "bind_id", "device_id", "bssid", "survey_id"}


def test_examples_are_given(doc):
    text = str(doc)
    assert text.count("'examples'") >= 5
