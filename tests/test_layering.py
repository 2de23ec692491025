"""The architecture's one direction of dependency (ARCHITECTURE.md)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _imports(package: str) -> list[tuple[str, str]]:
    found = []
    for path in (ROOT / package).rglob("*.py"):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                found += [(str(path.relative_to(ROOT)), a.name) for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found.append((str(path.relative_to(ROOT)), node.module))
    return found


@pytest.mark.parametrize(
    ("package", "forbidden"),
    [
        (
            "oil",
            (
                "fastapi",
                "sqlalchemy",
                "alembic",
                "starlette",
                "uvicorn",
                "httpx",
                "server",
                "client",
                "cli",
            ),
        ),
        ("client", ("fastapi", "sqlalchemy", "alembic", "starlette", "uvicorn", "server", "cli")),
        # services raise domain exceptions; only the HTTP layer (server/api) knows HTTP
        ("server/services", ("fastapi", "starlette")),
        ("server/organic", ("fastapi", "starlette")),
        # the CLI drives the app in process through fastapi.testclient only (uji-service)
        ("cli", ("starlette",)),
    ],
)
def test_layer_does_not_import(package: str, forbidden: tuple[str, ...]) -> None:
    bad = [(f, m) for f, m in _imports(package) if m.split(".")[0] in forbidden]
    assert not bad, f"{package}/ must not import {forbidden}: {bad}"
