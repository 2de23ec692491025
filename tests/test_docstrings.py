"""Every public function and class of ``oil`` and ``client`` has a numpydoc docstring with
an example (CONTRIBUTING.md, "Doctests").

What counts as public and what each docstring needs is defined in ``tools/doc_coverage.py``:
an ``Examples`` section with a ``>>>`` line (run by ``--doctest-modules`` in ``make test``),
``Parameters`` when there are arguments, ``Returns`` when there is a value.
``tests/docstrings_todo.txt`` lists the names not done yet with what each lacks; it only
shrinks: a name that gains what it lacked, or is gone, fails the test until its line is
removed or shortened, so the list stays exact.
"""

from __future__ import annotations

import ast
import functools
import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TODO = ROOT / "tests" / "docstrings_todo.txt"

_spec = importlib.util.spec_from_file_location("doc_coverage", ROOT / "tools" / "doc_coverage.py")
assert _spec is not None and _spec.loader is not None
dc = importlib.util.module_from_spec(_spec)
sys.modules["doc_coverage"] = dc  # dataclasses look their module up by name
_spec.loader.exec_module(dc)


@functools.cache
def _lacking(root: Path = ROOT) -> dict[str, frozenset[str]]:
    out = {}
    for n in dc.public_names(root):
        lacks = ([] if dc.has_example(n.doc) else ["Examples"]) + dc.missing_sections(n)
        if lacks:
            out[n.key] = frozenset(lacks)
    return out


def _todo() -> dict[str, frozenset[str]]:
    out = {}
    for line in TODO.read_text(encoding="utf-8").splitlines():
        if line.strip() and not line.startswith("#"):
            key, _, lacks = line.partition(": ")
            out[key] = frozenset(x.strip() for x in lacks.split(","))
    return out


def test_public_names_have_numpydoc_examples():
    todo = _todo()
    new = {
        k: sorted(v - todo.get(k, frozenset()))
        for k, v in _lacking().items()
        if v - todo.get(k, frozenset())
    }
    assert not new, (
        "public names without an Examples section (a >>> example) or without "
        f"Parameters/Returns: {new}"
    )


def test_todo_list_is_exact():
    found = _lacking()
    stale = {k: sorted(v - found.get(k, frozenset())) for k, v in _todo().items()}
    stale = {k: v for k, v in stale.items() if v}
    assert not stale, f"done now: remove from tests/docstrings_todo.txt: {stale}"


def test_todo_list_is_sorted_and_unique():
    keys = list(_todo())
    lines = [ln for ln in TODO.read_text(encoding="utf-8").splitlines() if ": " in ln]
    assert len(keys) == len(lines), "a name is listed twice"
    assert keys == sorted(keys)


def _names(tmp_path: Path, source: str) -> dict[str, object]:
    pkg = tmp_path / "oil" / "mod.py"
    pkg.parent.mkdir(parents=True, exist_ok=True)
    pkg.write_text(source)
    return {n.name: n for n in dc.public_names(tmp_path)}


def test_checker_finds_what_a_docstring_lacks(tmp_path):
    names = _names(
        tmp_path,
        '''
from dataclasses import dataclass
from enum import StrEnum

def bare(x: int) -> int:
    """Twice x."""

def done(x: int) -> int:
    """Twice x.

    Parameters
    ----------
    x : int

    Returns
    -------
    int

    Examples
    --------
    >>> done(2)
    4
    """

def no_heading() -> None:
    """>>> no_heading()"""

def _private(x): ...

@dataclass(frozen=True)
class Point:
    """A point.

    Examples
    --------
    >>> Point(1.0).x
    1.0
    """
    x: float

class Colour(StrEnum):
    """Colours.

    Examples
    --------
    >>> Colour.RED.value
    'red'
    """
    RED = "red"
''',
    )
    assert sorted(names) == ["Colour", "Point", "bare", "done", "no_heading"]
    assert not dc.has_example(names["bare"].doc)
    assert dc.missing_sections(names["bare"]) == ["Parameters", "Returns"]
    assert dc.has_example(names["done"].doc) and dc.missing_sections(names["done"]) == []
    assert not dc.has_example(names["no_heading"].doc)  # a >>> line without the section
    assert dc.missing_sections(names["no_heading"]) == []
    assert dc.missing_sections(names["Point"]) == ["Parameters"]  # a dataclass field
    assert dc.missing_sections(names["Colour"]) == []  # an enum takes no arguments


def test_checker_skips_private_modules_and_overloads(tmp_path):
    (tmp_path / "oil" / "_hidden.py").parent.mkdir(parents=True)
    (tmp_path / "oil" / "_hidden.py").write_text("def f(): ...\n")
    names = _names(
        tmp_path,
        "from typing import overload\n@overload\ndef g(x: int) -> int: ...\n"
        "def g(x):\n    return x\n",
    )
    assert list(names) == ["g"]
    assert isinstance(names["g"].node, ast.FunctionDef) and names["g"].node.lineno == 4


def test_client_names_are_those_of_all(tmp_path):
    (tmp_path / "oil").mkdir()
    c = tmp_path / "client"
    c.mkdir()
    (c / "_impl.py").write_text("class A:\n    pass\n\nclass B:\n    pass\n")
    (c / "__init__.py").write_text("from client._impl import A, B\n__all__ = ['A']\n")
    assert [n.key for n in dc.public_names(tmp_path)] == ["client/_impl.py::A"]
