"""The rest of the mechanical quality bar (CONTRIBUTING.md, "What the checks hold you to").

No file in ``server/`` over 500 lines; no import cycle among the modules of ``oil``,
``server``, ``client``, ``cli`` and ``tools`` (imports inside functions count too); environment
variables read only in ``server/settings.py``, apart from the listed library defaults read
at call time; a README of at most 120 lines and a CONTRIBUTING.md with the layout, the
checks and the commit-message rule. Function length, layering and docstrings have their
own tests (test_function_length.py, test_layering.py, test_docstrings.py).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("oil", "server", "client", "cli", "tools")
MAX_SERVER_FILE_LINES = 500
MAX_README_LINES = 120

#: Import cycles still present, each a set of modules; the list only shrinks.
KNOWN_CYCLES: frozenset[frozenset[str]] = frozenset()

#: (path, variable) read from the environment outside server/settings.py, inside a
#: function (at call time, never at import): where a library finds its data and its cache
#: without a server. Everything the service reads goes through server/settings.py.
ENVIRONMENT_DEFAULTS: frozenset[tuple[str, str]] = frozenset(
    {
        ("oil/datasets.py", "OIL_DATA_DIR"),  # the real data sets of evaluations and tests
        ("client/_device.py", "OIL_CACHE_DIR"),  # the device cache's default folder
    }
)


def _modules(root: Path, packages: tuple[str, ...]) -> dict[str, Path]:
    mods = {}
    for pkg in packages:
        for f in sorted((root / pkg).rglob("*.py")):
            parts = f.relative_to(root).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            mods[name] = f
    return mods


def _imports(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The modules of ``known`` that module ``name`` imports (absolute or relative)."""
    out = set()
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, *([node.module] if node.module else [])])
            targets = [base, *(f"{base}.{a.name}" for a in node.names)]
        out.update(t for t in targets if t in known and t != name)
    return out


def import_cycles(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES) -> set[frozenset[str]]:
    """Strongly connected components of more than one module in the import graph."""
    mods = _modules(root, packages)
    graph = {m: _imports(m, p, mods) for m, p in mods.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: set[frozenset[str]] = set()

    def visit(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.add(frozenset(comp))

    for m in sorted(graph):
        if m not in index:
            visit(m)
    return cycles


def test_no_server_file_over_500_lines():
    long = {
        str(p.relative_to(ROOT)): n
        for p in sorted((ROOT / "server").rglob("*.py"))
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_SERVER_FILE_LINES
    }
    assert not long, f"server files over {MAX_SERVER_FILE_LINES} lines (split them): {long}"


def test_no_new_import_cycle():
    new = import_cycles() - KNOWN_CYCLES
    assert not new, f"import cycles: {[sorted(c) for c in new]}"


def test_known_cycles_list_is_exact():
    stale = KNOWN_CYCLES - import_cycles()
    assert not stale, f"no longer cycles, remove from KNOWN_CYCLES: {[sorted(c) for c in stale]}"


def test_cycle_finder_finds_a_cycle(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from pkg import b\n")
    (pkg / "b.py").write_text("def f():\n    from . import a\n")  # deferred: still a cycle
    (pkg / "c.py").write_text("import pkg.a\n")
    assert import_cycles(tmp_path, ("pkg",)) == {frozenset({"pkg.a", "pkg.b"})}


def _environment_reads(path: Path) -> list[tuple[str, bool]]:
    """(variable or "?", inside a function) of every os.environ / os.getenv read."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    in_function: set[int] = set()
    for fn in ast.walk(tree):
        if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            in_function.update(id(n) for n in ast.walk(fn))
    reads = []
    for node in ast.walk(tree):
        var = None
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            f = node.func
            is_get = f.attr == "get" and ast.unparse(f.value) == "os.environ"
            if is_get or ast.unparse(f) == "os.getenv":
                arg = node.args[0] if node.args else None
                var = arg.value if isinstance(arg, ast.Constant) else "?"
        elif (
            isinstance(node, ast.Subscript)
            and isinstance(node.ctx, ast.Load)
            and ast.unparse(node.value) == "os.environ"
        ):
            var = node.slice.value if isinstance(node.slice, ast.Constant) else "?"
        if var is not None:
            reads.append((str(var), id(node) in in_function))
    return reads


def test_environment_read_only_in_settings():
    found = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if rel == "server/settings.py":
                continue
            for var, in_function in _environment_reads(path):
                if (rel, var) not in ENVIRONMENT_DEFAULTS or not in_function:
                    found.setdefault(rel, []).append(var)
    assert not found, f"environment read outside server/settings.py: {found}"


def test_environment_defaults_list_is_exact():
    present = {
        (rel, var)
        for rel, _ in ENVIRONMENT_DEFAULTS
        if (ROOT / rel).exists()
        for var, _ in _environment_reads(ROOT / rel)
    }
    assert present >= ENVIRONMENT_DEFAULTS, f"stale: {sorted(ENVIRONMENT_DEFAULTS - present)}"


def test_environment_reads_are_found(tmp_path):
    f = tmp_path / "m.py"
    f.write_text(
        "import os\nA = os.environ['OIL_A']\n"
        "def g():\n    return os.getenv('OIL_B'), os.environ.get('OIL_C')\n"
        "def h():\n    os.environ['OIL_D'] = 'x'\n"  # a write: not a read
    )
    assert sorted(_environment_reads(f)) == [("OIL_A", False), ("OIL_B", True), ("OIL_C", True)]


def test_readme_is_short():
    n = len((ROOT / "README.md").read_text(encoding="utf-8").splitlines())
    assert n <= MAX_README_LINES, f"README.md has {n} lines; figures go to docs/results.md"


def test_contributing_states_layout_checks_and_commit_rule():
    text = (ROOT / "CONTRIBUTING.md").read_text(encoding="utf-8")
    for heading in ("## Layout", "## Set up and run the checks", "## Commit messages"):
        assert heading in text
    assert "72 characters" in text and "make lint" in text and "make test" in text
