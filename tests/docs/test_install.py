"""The install tables (docs/sdk.md in full, the README's in short) say what each extra of
pyproject.toml brings: docs/sdk.md names every requirement of the base install and of each
extra (through the extras it includes), and neither names a package the extra lacks."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]


def _name(requirement: str) -> str:
    return re.split(r"[\s\[<>=!~;]", requirement, maxsplit=1)[0].lower()


def _brings(extra: str | None) -> set[str]:
    """What ``pip install oil`` (None) or ``oil[extra]`` adds, following ``oil[...]``."""
    reqs = PROJECT["dependencies"] if extra is None else PROJECT["optional-dependencies"][extra]
    out: set[str] = set()
    for req in reqs:
        inner = re.fullmatch(r"oil\[([\w,]+)\]", req.strip())
        if inner:
            out |= set().union(*(_brings(e) for e in inner.group(1).split(",")))
        else:
            out.add(_name(req))
    return out


def _rows(doc: str) -> dict[str | None, str]:
    """The "brings" cell of each install row of ``doc``, by extra (None: the base)."""
    out: dict[str | None, str] = {}
    for line in (ROOT / doc).read_text(encoding="utf-8").splitlines():
        m = re.match(r"\| `pip install (?:oil|'oil\[(\w+)\]')`[^|]*\|[^|]*\| (.*) \|$", line)
        if m:
            out[m.group(1)] = m.group(2).lower()
    return out


def _named(cell: str) -> set[str]:
    return set(re.findall(r"[a-z][\w-]*", cell))


@pytest.mark.parametrize("extra", [None, "floorplan", "server", "cli"])
def test_the_sdk_page_names_everything_an_install_brings(extra):
    cell = _rows("docs/sdk.md")[extra]
    missing = sorted(_brings(extra) - _named(cell))
    assert not missing, f"docs/sdk.md, oil[{extra}]: {missing} not named"


@pytest.mark.parametrize("doc", ["README.md", "docs/sdk.md"])
def test_no_table_names_a_package_the_install_lacks(doc):
    every = set().union(*(_brings(e) for e in [None, *PROJECT["optional-dependencies"]]))
    for extra, cell in _rows(doc).items():
        base = _brings(None) if extra is None else _brings(extra) - _brings(None)
        named = _named(cell) & every  # words of the cell that are some package's name
        assert named <= base, f"{doc}, oil[{extra}]: {sorted(named - base)} not in it"
    assert set(_rows(doc)) == {None, "floorplan", "server", "cli"}
