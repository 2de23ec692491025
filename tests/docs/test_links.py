"""The documents point at things that exist: every relative link (and its #anchor) in
README.md, CONTRIBUTING.md and docs/*.md resolves, and every repository path they name
(backticked, or plain like tests/client/test_clock.py) is a file or folder of the
repository, so a renamed module breaks a test, not a reader.

A path counts when it starts with a top-level folder of the repository (``oil/``,
``server/``, ...) or, backticked in docs/, with one of docs/'s own folders. Braces expand
(``oil/localize/{hybrid,naive_bayes}.py``), an optional ``[part]`` and ``*`` are globs,
``<placeholders>`` are skipped, ``path:line`` keeps only the path, and ``path::test`` must
name a test (or class) of that file. A backticked bare module name (``voronoi.py``) must be
the name of some file in the repository; a web path under ``/ui/`` must be a file the
server serves from ``server/web/static/``. In fenced code blocks a path counts unless it
follows an option or a redirection (``--json docs/x.json``, ``> out.txt``: what the
command writes).
"""

from __future__ import annotations

import re
import unicodedata
from itertools import product
from pathlib import Path

import pytest

from tests.docs import doc_text

ROOT = Path(__file__).resolve().parents[2]
DOCS = sorted([ROOT / "README.md", ROOT / "CONTRIBUTING.md", *(ROOT / "docs").glob("*.md")])
TOP = ("oil", "server", "client", "cli", "tests", "docs", "bench", "migrations", "examples")
TOP += ("tools", ".ci", ".github")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)|!\[[^\]]*\]\(([^)\s]+)\)")
TICKED = re.compile(r"`([^`\s]+)`")
#: a repository path in plain prose (``tests/client/test_clock.py``), not inside a longer word
PLAIN = re.compile(rf"(?<![\w/.{{-])((?:{'|'.join(TOP[:-2])})/(?>[\w./-]*\w))(?![\w{{<*/])")
#: test ids named as they were, in the sentence that says what they became
RENAMED_TESTS = {
    "tests/browser/test_view_live.py::test_a_posted_position_appears_within_two_seconds",
}
SKIP_EXTERNAL = re.compile(r"^(https?:|mailto:)")


def _prose(path: Path) -> str:
    """The document without its fenced code blocks (commands are checked elsewhere)."""
    return FENCE.sub("", doc_text(path))


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"`|\*\*|\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip()).lower()
    text = "".join(c for c in text if c in " -_" or unicodedata.category(c)[0] in "LN")
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    """Every anchor the headings of a markdown file define (GitHub numbers repeats)."""
    seen: dict[str, int] = {}
    out = set()
    for line in _prose(path).splitlines():
        m = re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        slug = _slug(m.group(1))
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def _expand(token: str) -> list[str]:
    """Brace expansion of one path, an optional ``[x]`` a glob: ``a/{b,c}[_x].py`` ->
    ``a/b*.py``, ``a/c*.py``."""
    parts = re.split(r"(\{[^{}]*\})", re.sub(r"(\[[^\[\]]*\])+", "*", token))
    choices = [p[1:-1].split(",") if p.startswith("{") else [p] for p in parts]
    return ["".join(c) for c in product(*choices)]


def _exists(base: Path, rel: str) -> bool:
    """Whether ``rel`` (maybe a glob) names something under ``base``."""
    if any(c in rel for c in "*?"):
        return any(base.glob(rel))
    return (base / rel).exists()


def _repo_names() -> set[str]:
    """The names of the files of the repository, outside the venv and caches."""
    skip = {".venv", ".git", "node_modules", "__pycache__", ".mypy_cache", ".ruff_cache"}
    return {
        p.name
        for p in ROOT.rglob("*")
        if p.is_file() and not skip.intersection(p.relative_to(ROOT).parts)
    }


def _broken_links(path: Path) -> list[str]:
    out = []
    for m in LINK.finditer(_prose(path)):
        target = m.group(1) or m.group(2)
        if SKIP_EXTERNAL.match(target):
            continue
        file_part, _, anchor = target.partition("#")
        dest = (path.parent / file_part).resolve() if file_part else path
        if not dest.exists():
            out.append(f"{target} (no such file)")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            out.append(f"{target} (no such heading)")
    return out


def _path_tokens(path: Path) -> list[str]:
    """The tokens of a document that name a repository path, each once, in order."""
    local = {p.name for p in (ROOT / "docs").iterdir() if p.is_dir()}
    prefixes = TOP + tuple(local) if path.parent.name == "docs" else TOP
    out = []
    for token in TICKED.findall(doc_text(path)):
        token = token.strip(".,;").removeprefix("./")
        head = token.split("/", 1)[0]
        repo_path = "/" in token and head in prefixes or token.startswith("/ui/")
        if repo_path or re.fullmatch(r"[\w.-]+\.(py|md)", token):
            out.append(token)
    return list(dict.fromkeys(out + PLAIN.findall(_prose(path)) + _code_inputs(path)))


def _code_inputs(path: Path) -> list[str]:
    """The repository paths of a document's fenced code, but for a command's outputs."""
    out = []
    for block in FENCE.finditer(doc_text(path)):
        for line in block.group(0).splitlines():
            for m in PLAIN.finditer(line):
                if not re.search(r"(--[\w-]+[ =]|>\s*|-o\s+)$", line[: m.start()]):
                    out.append(m.group(1))
    return out


def _broken_paths(path: Path, names: set[str]) -> list[str]:
    out = []
    for token in _path_tokens(path):
        if "<" in token or "..." in token or "…" in token:
            continue  # a placeholder, not a path
        bare = re.split(r"::|:(?=\d)", token)[0]
        for rel in _expand(bare):
            if rel.startswith("/ui/"):
                ok = _exists(ROOT / "server" / "web" / "static", rel.removeprefix("/ui/"))
            elif "/" not in rel:
                ok = rel in names
            else:
                ok = _exists(ROOT, rel) or _exists(path.parent, rel)
            if not ok:
                out.append(token if rel == bare else f"{token} -> {rel}")
        if "::" in token and (ROOT / bare).is_file() and token not in RENAMED_TESTS:
            test = re.split(r"[\[(]", token.split("::")[-1])[0]
            text = (ROOT / bare).read_text(encoding="utf-8")
            if not re.search(rf"^\s*(?:async )?(?:def|class) {re.escape(test)}\b", text, re.M):
                out.append(f"{token} (no such test)")
    return out


@pytest.fixture(scope="module")
def names() -> set[str]:
    return _repo_names()


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_resolves(doc: Path) -> None:
    broken = _broken_links(doc)
    assert not broken, "\n".join(broken)


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_backticked_repository_path_exists(doc: Path, names: set[str]) -> None:
    broken = _broken_paths(doc, names)
    assert not broken, "\n".join(broken)


def test_the_checks_catch_a_broken_link_a_missing_path_and_a_missing_heading(tmp_path):
    doc = tmp_path / "docs" / "page.md"
    doc.parent.mkdir()
    doc.write_text(
        "# A page\n\n[ok](#a-page) [gone](nowhere.md) [bad](#no-such-heading)\n"
        "`oil/no_such_module.py`, `oil/{localize,nowhere}/`, `no_such_file.py`,\n"
        "run tests/oil/test_nowhere.py; `oil/localize/` and `x.py` exist.\n"
        "`tests/docs/test_links.py::test_no_such_test`, `tests/docs/test_links.py::_slug`\n"
        "```sh\npython bench/no_bench.py --json docs/new.json > docs/new.txt\n```\n"
        "It said ~~`oil/gone.py`, [gone](gone.md)~~ before.\n",
        encoding="utf-8",
    )
    assert _broken_links(doc) == ["nowhere.md (no such file)", "#no-such-heading (no such heading)"]
    assert _broken_paths(doc, {"x.py"}) == [
        "oil/no_such_module.py",
        "oil/{localize,nowhere}/ -> oil/nowhere/",
        "no_such_file.py",
        "tests/docs/test_links.py::test_no_such_test (no such test)",
        "tests/oil/test_nowhere.py",
        "bench/no_bench.py",
    ]
