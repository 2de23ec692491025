"""Schemathesis fuzzing against the app's own OpenAPI schema: the document is the contract.

Every operation of the schema gets ``MAX_EXAMPLES`` generated requests (hypothesis,
derandomised, so the run is bounded and repeatable). Requests carry an admin token
(admins may call every endpoint) so generated bodies reach the handlers instead of
stopping at 401; the tiny building is imported first so path parameters can name real
buildings and floors. Every response must conform to the schema: no 5xx, a status the
operation declares, a declared content type, a body valid against the declared schema
(error responses: the Problem schema, as ``application/problem+json``).
"""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis.checks import (
    content_type_conformance,
    not_a_server_error,
    response_schema_conformance,
    status_code_conformance,
)

MAX_EXAMPLES = 20
CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
]

REAL = {"building": "tiny", "floor": "1"}


def _realistic(case) -> None:
    """Point path parameters and bind bodies at the imported tiny building."""
    for key, value in REAL.items():
        if case.path_parameters and key in case.path_parameters:
            case.path_parameters[key] = value
    if isinstance(case.body, dict) and "space" in case.body:
        case.body["building"], case.body["space"] = "tiny", "1-A"
        case.body["start"], case.body["end"] = "2026-01-05T09:00:00Z", "2026-01-05T09:01:00Z"
        for scan in case.body.get("scans") or ():
            if isinstance(scan, dict):
                scan["timestamp"] = "2026-01-05T09:00:30Z"


@pytest.fixture
def api_schema(app, imported):
    return schemathesis.openapi.from_asgi("/openapi.json", app)


@pytest.mark.parametrize("db_backend", ["sqlite"], indirect=True)
def test_schema_lists_every_endpoint(app):
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    ops = {(op.ok().method.upper(), op.ok().path) for op in schema.get_all_operations()}
    assert ("POST", "/v1/binds") in ops and (
        "POST",
        "/v1/admin/buildings/{building}/floorplan",
    ) in ops
    mine = {
        ("GET", "/healthz"),
        ("POST", "/v1/scans"),
        ("GET", "/v1/binds/{bind_id}"),
        ("GET", "/v1/buildings"),
        ("GET", "/v1/buildings/{building}"),
        ("GET", "/v1/buildings/{building}/floors"),
        ("GET", "/v1/buildings/{building}/floors/{floor}/spaces"),
        ("POST", "/v1/surveys"),
        ("GET", "/v1/surveys/{survey_id}"),
        ("GET", "/v1/fingerprints/cells"),
    }
    assert mine <= ops  # later issues add more; the fuzz test covers them all


def test_every_response_conforms_to_the_schema(api_schema, admin_token):
    headers = {"Authorization": f"Bearer {admin_token}"}
    failures: list[str] = []
    seen: dict[str, int] = {}
    observed: dict[str, set[int]] = {}
    operations = list(api_schema.get_all_operations())
    for result in operations:
        operation = result.ok()

        @given(case=operation.as_strategy(), real=st.booleans())
        @settings(
            max_examples=MAX_EXAMPLES,
            deadline=None,
            suppress_health_check=list(HealthCheck),
            derandomize=True,
            database=None,
        )
        def run(case, real: bool) -> None:
            if real:  # half the cases name real things, so they get past the 404s
                _realistic(case)
            response = case.call(headers=headers)
            key = f"{case.method} {case.path}"
            seen[key] = seen.get(key, 0) + 1
            observed.setdefault(key, set()).add(response.status_code)
            try:
                case.validate_response(response, checks=CHECKS)
            except Exception as exc:  # a failed check: collected, reported together
                failures.append(
                    f"{key} {case.path_parameters} {case.query} -> {response.status_code}: "
                    f"{type(exc).__name__}: {str(exc)[:400]} | {response.text[:200]}"
                )

        run()
    assert len(seen) == len(operations) and all(n >= 1 for n in seen.values()), seen
    undeclared = _undeclared(api_schema.raw_schema, observed)
    assert not undeclared, undeclared
    assert not failures, "\n".join(failures[:10])


def _undeclared(doc: dict, observed: dict[str, set[int]]) -> dict[str, set[int]]:
    """Per operation, the observed statuses its responses do not declare."""
    out = {}
    for key, statuses in observed.items():
        method, path = key.split(" ", 1)
        declared = doc["paths"][path][method.lower()]["responses"]
        missing = {s for s in statuses if str(s) not in declared and "default" not in declared}
        if missing:
            out[key] = missing
    return out
