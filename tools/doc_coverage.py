"""How many public names of ``oil`` and ``client`` have numpydoc docstrings with examples.

Public names: in ``oil``, the module-level functions and classes whose name does not start
with ``_``, in modules whose path has no part starting with ``_`` (``__init__.py`` counted;
``@overload`` stubs are not counted, their implementation is); in ``client``, the names of
``client.__all__``, found where they are defined (``client/_models.py`` ...).

A docstring is checked for:

- an example: a numpydoc ``Examples`` section holding a ``>>>`` line (run by ``make test``:
  ``--doctest-modules``);
- its sections: ``Parameters`` when a function takes arguments (``self``/``cls`` aside) or a
  class has constructor fields (dataclass fields or ``__init__`` arguments; ``Attributes``
  also counts for a class), ``Returns`` (or ``Yields``) when a function's return annotation
  is not ``None``.

``tests/test_docstrings.py`` fails on a public name that lacks either, outside its
allowlists. Usage: ``python tools/doc_coverage.py [ROOT] [--missing]`` (``--missing`` lists
what each name lacks).
"""

from __future__ import annotations

import ast
import re
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _section(title: str) -> re.Pattern[str]:
    return re.compile(rf"^[ \t]*{title}[ \t]*\n[ \t]*-{{3,}}[ \t]*$", re.MULTILINE)


_EXAMPLES = _section("Examples")
_PARAMETERS = _section("Parameters")
_ATTRIBUTES = _section("Attributes")
_RETURNS = _section("(?:Returns|Yields)")


@dataclass(frozen=True)
class PublicName:
    """One public function or class: where it is defined and its AST node."""

    path: str  # relative to the root, with "/"
    name: str
    node: ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef

    @property
    def key(self) -> str:
        return f"{self.path}::{self.name}"

    @property
    def doc(self) -> str:
        return ast.get_docstring(self.node) or ""


def _is_overload(decorator: ast.expr) -> bool:
    """``@overload`` or ``@typing.overload``."""
    name = decorator.attr if isinstance(decorator, ast.Attribute) else getattr(decorator, "id", "")
    return name == "overload"


def _defs(path: Path) -> dict[str, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            if any(_is_overload(d) for d in node.decorator_list):
                continue  # a typing stub: the implementation is counted
            out[node.name] = node
    return out


def _oil_names(root: Path) -> Iterator[PublicName]:
    for p in sorted((root / "oil").rglob("*.py")):
        parts = p.relative_to(root).parts
        if any(part.startswith("_") and part != "__init__.py" for part in parts):
            continue
        rel = p.relative_to(root).as_posix()
        for name, node in _defs(p).items():
            if not name.startswith("_"):
                yield PublicName(rel, name, node)


def _client_names(root: Path) -> Iterator[PublicName]:
    init = root / "client" / "__init__.py"
    if not init.exists():
        return
    tree = ast.parse(init.read_text(encoding="utf-8"))
    exported: list[str] = []
    origin: dict[str, str] = {}
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("client"):
            for alias in node.names:
                origin[alias.asname or alias.name] = node.module
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets
        ):
            exported = [ast.literal_eval(e) for e in node.value.elts]  # type: ignore[attr-defined]
    local = _defs(init)
    for name in sorted(exported):
        if name in local:
            yield PublicName("client/__init__.py", name, local[name])
        elif name in origin:
            path = root / Path(*origin[name].split(".")).with_suffix(".py")
            node = _defs(path).get(name)
            if node is not None:
                yield PublicName(path.relative_to(root).as_posix(), name, node)


def public_names(root: Path = ROOT) -> list[PublicName]:
    """The public functions and classes of ``oil`` and ``client``."""
    return [*_oil_names(root), *_client_names(root)]


def has_example(doc: str) -> bool:
    """A numpydoc ``Examples`` section with at least one ``>>>`` line after its heading."""
    m = _EXAMPLES.search(doc)
    return m is not None and ">>>" in doc[m.end() :]


def _arguments(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> list[str]:
    a = fn.args
    names = [x.arg for x in (*a.posonlyargs, *a.args, *a.kwonlyargs)]
    names += [x.arg for x in (a.vararg, a.kwarg) if x is not None]
    return [n for n in names if n not in ("self", "cls")]


def _returns_value(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    r = fn.returns
    if r is None:
        return False
    return not (isinstance(r, ast.Constant) and r.value is None) and not (
        isinstance(r, ast.Name) and r.id in ("None", "NoReturn", "Never")
    )


def _is_enum(cls: ast.ClassDef) -> bool:
    bases = {b.attr if isinstance(b, ast.Attribute) else getattr(b, "id", "") for b in cls.bases}
    return bool(bases & {"Enum", "StrEnum", "IntEnum", "Flag", "IntFlag"})


def _class_takes_arguments(cls: ast.ClassDef) -> bool:
    if _is_enum(cls):
        return False
    for node in cls.body:
        if isinstance(node, ast.FunctionDef) and node.name == "__init__":
            return bool(_arguments(node))
    is_dataclass = any(
        "dataclass" in ast.unparse(d) or "BaseModel" in ast.unparse(d) for d in cls.decorator_list
    ) or any("BaseModel" in ast.unparse(b) or "NamedTuple" in ast.unparse(b) for b in cls.bases)
    return is_dataclass and any(
        isinstance(n, ast.AnnAssign)
        and isinstance(n.target, ast.Name)
        and "ClassVar" not in ast.unparse(n.annotation)
        for n in cls.body
    )


def missing_sections(name: PublicName) -> list[str]:
    """The numpydoc sections ``name``'s docstring lacks (``[]`` when complete)."""
    doc, node = name.doc, name.node
    out = []
    if isinstance(node, ast.ClassDef):
        if (
            _class_takes_arguments(node)
            and not _PARAMETERS.search(doc)
            and not _ATTRIBUTES.search(doc)
        ):
            out.append("Parameters")
    else:
        if _arguments(node) and not _PARAMETERS.search(doc):
            out.append("Parameters")
        if _returns_value(node) and not _RETURNS.search(doc):
            out.append("Returns")
    return out


def counts(root: Path = ROOT) -> dict[str, list[int]]:
    """{package: [public names, with an example, with complete numpydoc sections]}."""
    rows: dict[str, list[int]] = {}
    for n in public_names(root):
        parts = n.path.split("/")
        key = parts[1] if parts[0] == "oil" and len(parts) > 2 else n.path
        if parts[0] == "client":
            key = "client"
        row = rows.setdefault(key, [0, 0, 0])
        row[0] += 1
        row[1] += has_example(n.doc)
        row[2] += not missing_sections(n)
    return rows


def main() -> None:
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    root = Path(args[0]) if args else ROOT
    if "--missing" in sys.argv:
        for n in public_names(root):
            lacks = ([] if has_example(n.doc) else ["Examples"]) + missing_sections(n)
            if lacks:
                print(f"{n.key}: {', '.join(lacks)}")
        return
    rows = counts(root)
    for key, (n, ex, npd) in sorted(rows.items()):
        print(f"{key:20s} public {n:4d}  example {ex:4d}  numpydoc {npd:4d}")
    tot = [sum(r[i] for r in rows.values()) for i in range(3)]
    print(f"{'total':20s} public {tot[0]:4d}  example {tot[1]:4d}  numpydoc {tot[2]:4d}")


if __name__ == "__main__":
    main()
