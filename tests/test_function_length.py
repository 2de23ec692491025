"""No function over 80 lines outside migrations/ and bench/ (CONTRIBUTING.md): oil, server,
client, cli, tools and the tests are scanned.

A long function is split into named steps. ``KNOWN_LONG`` lists the functions still over the
limit; it only shrinks: a listed function that is now short, or gone, fails the test too, so
the list is kept exact.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 80
PACKAGES = ("oil", "server", "client", "cli", "tools", "tests")

#: (path, qualified name) of functions still over MAX_LINES, to be split by their owners.
KNOWN_LONG: frozenset[tuple[str, str]] = frozenset()


def _functions(tree: ast.AST, prefix: str = ""):
    """(qualified name, node) of every function and method, nested ones included."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield prefix + node.name, node
            yield from _functions(node, f"{prefix}{node.name}.")
        elif isinstance(node, ast.ClassDef):
            yield from _functions(node, f"{prefix}{node.name}.")
        else:
            yield from _functions(node, prefix)


def long_functions(root: Path = ROOT) -> dict[tuple[str, str], int]:
    """{(path, qualified name): lines} of the functions longer than MAX_LINES (decorators
    excluded, docstring included)."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            tree = ast.parse(path.read_text(encoding="utf-8"), filename=rel)
            for name, node in _functions(tree):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_LINES:
                    out[(rel, name)] = n
    return out


def test_no_function_over_the_limit():
    found = long_functions()
    new = {k: v for k, v in found.items() if k not in KNOWN_LONG}
    assert not new, f"functions over {MAX_LINES} lines (split them into named steps): {new}"


def test_known_long_list_is_exact():
    stale = sorted(KNOWN_LONG - set(long_functions()))
    assert not stale, f"no longer over {MAX_LINES} lines, remove from KNOWN_LONG: {stale}"


def test_counts_a_long_function(tmp_path):
    body = "\n".join(f"        x{i} = {i}" for i in range(MAX_LINES))
    (tmp_path / "oil").mkdir()
    (tmp_path / "oil" / "m.py").write_text(
        f"class C:\n    def short(self):\n        return 1\n\n    def long(self):\n{body}\n"
        "def fits():\n" + "\n".join(f"    y{i} = {i}" for i in range(MAX_LINES - 1)) + "\n"
    )
    assert long_functions(tmp_path) == {("oil/m.py", "C.long"): MAX_LINES + 1}
