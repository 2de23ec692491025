"""How many public names of ``oil/`` have a docstring example and numpydoc sections.

Public: module-level functions and classes whose name does not start with ``_``, in modules
whose path has no part starting with ``_`` (``__init__.py`` counted). An example is a
``>>>`` line (run by ``make test``: ``--doctest-modules``); numpydoc sections are a
``Parameters`` or ``Returns`` heading. Usage: ``python tools/doc_coverage.py [ROOT]``.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path


def _is_overload(decorator: ast.expr) -> bool:
    """``@overload`` or ``@typing.overload``."""
    name = decorator.attr if isinstance(decorator, ast.Attribute) else getattr(decorator, "id", "")
    return name == "overload"


def counts(root: Path) -> dict[str, list[int]]:
    """{package: [public names, with an example, with numpydoc sections]}."""
    rows: dict[str, list[int]] = {}
    for p in sorted((root / "oil").rglob("*.py")):
        parts = p.relative_to(root).parts
        if any(part.startswith("_") and part != "__init__.py" for part in parts):
            continue
        key = parts[1] if len(parts) > 2 else "/".join(parts)
        for node in ast.parse(p.read_text(encoding="utf-8")).body:
            if isinstance(node, ast.FunctionDef | ast.ClassDef) and not node.name.startswith("_"):
                if any(_is_overload(d) for d in node.decorator_list):
                    continue  # a typing stub: the implementation is counted
                doc = ast.get_docstring(node) or ""
                row = rows.setdefault(key, [0, 0, 0])
                row[0] += 1
                row[1] += ">>>" in doc
                row[2] += "Parameters\n" in doc or "Returns\n" in doc
    return rows


def main() -> None:
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1]
    rows = counts(root)
    for key, (n, ex, npd) in sorted(rows.items()):
        print(f"{key:20s} public {n:4d}  example {ex:4d}  numpydoc {npd:4d}")
    tot = [sum(r[i] for r in rows.values()) for i in range(3)]
    print(f"{'total':20s} public {tot[0]:4d}  example {tot[1]:4d}  numpydoc {tot[2]:4d}")


if __name__ == "__main__":
    main()
