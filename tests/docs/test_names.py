"""The code names the documents use exist: every backticked dotted name of a package
(``oil.localize.defaults.make_localizer``, ``server.sqlite_writer.FairLock``) imports and
resolves attribute by attribute, and every backticked ``Class.member`` of a class defined
in ``oil/``, ``server/``, ``client/`` or ``cli/`` names a method, attribute or field of it
(or of a base class defined there)."""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

from tests.docs import doc_text

ROOT = Path(__file__).resolve().parents[2]
DOCS = sorted([ROOT / "README.md", ROOT / "CONTRIBUTING.md", *(ROOT / "docs").glob("*.md")])
PACKAGES = ("oil", "server", "client", "cli")
DOTTED = re.compile(r"`((?:oil|server|client|cli)(?:\.\w+)+)(?:\([^`]*\))?`")
MEMBER = re.compile(r"`([A-Z]\w+)\.(\w+)")
#: names that are not code, or that a sentence names as gone
NOT_CODE = {
    "oil.db": "the demo's SQLite file",
    "oil.request": "the request logger's name",
    "oil.fingerprints": "the fingerprint wire format's name",
    "server.api.deps.writer_user": "history: 'now writer_user_in'",
    "client.use_cache": "the first SDK's, in the sentence naming what replaced it",
    "client.prefetch": "the same sentence",
    "client.localize": "the same sentence",
    "OilClient.use_cache": "the first SDK's, in the sentence naming what replaced it",
}


def _resolves(name: str) -> bool:
    """Whether ``name`` is a module, or a module's attribute path (fields count)."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for attr in parts[i:]:
            fields = {
                **getattr(obj, "__dataclass_fields__", {}),
                **getattr(obj, "model_fields", {}),
            }
            if attr in fields and not hasattr(obj, attr):
                return True  # a field without a class default: it exists on instances
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def _class_members() -> dict[str, set[str]]:
    """Every class of the packages by name: its methods, class attributes, annotated
    fields and ``self.x`` assignments, with its in-package bases' (by name)."""
    own: dict[str, set[str]] = {}
    bases: dict[str, set[str]] = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
                if isinstance(node, ast.ClassDef):
                    own.setdefault(node.name, set()).update(_members(node))
                    bases.setdefault(node.name, set()).update(
                        ast.unparse(b).split(".")[-1].split("[")[0] for b in node.bases
                    )

    def members(name: str, seen: frozenset[str] = frozenset()) -> set[str]:
        out = set(own.get(name, ()))
        for base in bases.get(name, set()) - seen - {name}:
            out |= members(base, seen | {name})
        return out

    return {name: members(name) for name in own}


def _members(node: ast.ClassDef) -> set[str]:
    out = set()
    for n in ast.walk(node):
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
            out.add(n.name)
        targets = (
            n.targets
            if isinstance(n, ast.Assign)
            else [n.target]
            if isinstance(n, ast.AnnAssign)
            else []
        )
        for t in targets:
            if isinstance(t, ast.Name):
                out.add(t.id)
            elif (
                isinstance(t, ast.Attribute)
                and isinstance(t.value, ast.Name)
                and t.value.id == "self"
            ):
                out.add(t.attr)
    return out


@pytest.fixture(scope="module")
def members() -> dict[str, set[str]]:
    return _class_members()


def _unknown(text: str, members: dict[str, set[str]]) -> list[str]:
    dotted = [n for n in dict.fromkeys(DOTTED.findall(text)) if n not in NOT_CODE]
    out = [n for n in dotted if not _resolves(n)]
    for cls, attr in dict.fromkeys(MEMBER.findall(text)):
        name = f"{cls}.{attr}"
        if cls in members and attr not in members[cls] and name not in NOT_CODE:
            out.append(name)
    return out


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_code_name_exists(doc: Path, members) -> None:
    unknown = _unknown(doc_text(doc), members)
    assert not unknown, "\n".join(unknown)


def test_the_check_catches_a_moved_name_and_a_missing_member(members):
    text = "`server.db.FairLock`, `server.sqlite_writer.FairLock`, `oil.localize`, "
    text += "`OilDevice.localize(scan)`, `OilDevice.locate`, `client.Scan.timestamp`"
    assert _unknown(text, members) == ["server.db.FairLock", "OilDevice.locate"]


def test_the_exceptions_are_still_named():
    text = " ".join(doc_text(d) for d in DOCS)
    named = set(DOTTED.findall(text)) | {f"{c}.{a}" for c, a in MEMBER.findall(text)}
    assert set(NOT_CODE) <= named, sorted(set(NOT_CODE) - named)
