"""The commands and settings the documents name are the ones the code has: every option of
an ``oil ...`` command line in README.md, CONTRIBUTING.md and docs/*.md (inline or in a
code block) is an option of that command, with a value among its choices; every ``OIL_*``
variable named is read by something (a setting of ``server/settings.py``, an option's
``envvar``, the compose file, the data/cache/test defaults); and the defaults of the
settings tables (``| `OIL_X` | default | ...``) are the settings' defaults (the compose
file's in the Docker section)."""

from __future__ import annotations

import re
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import click
import pytest
import yaml

from cli.main import cli as oil
from tests.docs import doc_text
from tests.test_compose import _settings_env_names

ROOT = Path(__file__).resolve().parents[2]
DOCS = sorted([ROOT / "README.md", ROOT / "CONTRIBUTING.md", *(ROOT / "docs").glob("*.md")])
COMMAND = re.compile(r"(?:^|[\s$(/])oil ((?:[a-z][\w-]*\s*)+)(.*)")
OPTION = re.compile(r"(?<![\w-])(--[a-z][\w-]*)")
#: named in the documents on purpose though nothing reads them
NOT_SETTINGS = {
    "OIL_BIND_FOLLOWUP": "docs/organic-service.md: a change tried and not kept",
    "OIL_LOGFORMAT": "docs/testing.md: the misspelling a test catches",
}
OTHER_READERS = {"OIL_DATA_DIR", "OIL_CACHE_DIR", "OIL_TEST_PG_URL"}


def _spans(text: str) -> list[str]:
    """Inline code and the lines of fenced code (continuations joined)."""
    blocks = re.findall(r"```[\w-]*\n(.*?)```", text, flags=re.S)
    lines = [line for b in blocks for line in b.replace("\\\n", " ").splitlines()]
    return re.findall(r"`([^`\n]+)`", text) + lines


def _resolve(words: list[str]) -> tuple[click.Command, list[str]]:
    cmd, path = oil, []
    for word in words:
        sub = cmd.get_command(click.Context(cmd), word) if isinstance(cmd, click.Group) else None
        if sub is None:
            break
        cmd, path = sub, [*path, word]
    return cmd, path


def _wrong_options(text: str) -> list[str]:
    out = []
    for span in _spans(text):
        for m in COMMAND.finditer(span):
            words = m.group(1).split()
            cmd, path = _resolve(words)
            if not path:
                continue
            rest = " ".join(words[len(path) :]) + " " + m.group(2)
            rest = re.split(r"\s\|\s|&&|;|\boil\b", rest)[0]  # up to the next command
            known = {o for p in cmd.params for o in (*p.opts, *p.secondary_opts)} | {"--help"}
            name = " ".join(["oil", *path])
            out += [f"{name} {o}" for o in OPTION.findall(rest) if o not in known]
            for p in cmd.params:
                if isinstance(p.type, click.Choice):
                    for o in p.opts:
                        for v in re.findall(rf"{re.escape(o)}[ =]([a-z][\w.-]*)", rest):
                            if v not in p.type.choices:
                                out.append(f"{name} {o} {v}: not one of {p.type.choices}")
    return out


def _read_names() -> set[str]:
    """Every ``OIL_*`` name something reads."""
    names = _settings_env_names() | OTHER_READERS

    def walk(cmd: click.Command) -> None:
        names.update(p.envvar for p in cmd.params if isinstance(getattr(p, "envvar", 0), str))
        if isinstance(cmd, click.Group):
            for sub in cmd.list_commands(click.Context(cmd)):
                walk(cmd.get_command(click.Context(cmd), sub))

    walk(oil)
    compose = (ROOT / "docker-compose.yml").read_text(encoding="utf-8")
    return names | set(re.findall(r"\$\{(OIL_\w+)", compose))


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_option_named_is_an_option_of_its_command(doc: Path) -> None:
    wrong = _wrong_options(doc_text(doc))
    assert not wrong, "\n".join(wrong)


def test_every_oil_variable_named_is_read_by_something() -> None:
    read = _read_names()
    named = {
        (doc.name, v)
        for doc in DOCS
        for v in re.findall(r"\bOIL_[A-Z0-9_]*[A-Z0-9]\b(?!_?<)", doc_text(doc))
    }
    unread = sorted((d, v) for d, v in named if v not in read and v not in NOT_SETTINGS)
    assert not unread, unread
    assert {v for _, v in named} >= set(NOT_SETTINGS)  # the exceptions are still needed


def _default_of(cell: str) -> Any:
    """A table's default cell as a value: ``5 s`` -> 5.0, ``none (never)`` -> None, ..."""
    word = cell.strip().strip("`").split()[0].strip("`")
    if word.lower() in ("none", "off"):
        return None
    if re.fullmatch(r"\d{4}-\d\d-\d\dT[\d:]+Z", word):
        return datetime.fromisoformat(word.replace("Z", "+00:00"))
    try:
        return float(word)
    except ValueError:
        return word


def _same(doc: Any, code: Any) -> bool:
    if isinstance(code, bool):
        return doc in (float(code), str(code).lower())
    if isinstance(code, timedelta):
        return doc == code.total_seconds()
    if isinstance(code, (int, float)) and isinstance(doc, float):
        return doc == float(code)
    return doc == code


def _table_defaults() -> list[tuple[str, str, str, str]]:
    """(document, section, variable, default cell) of every settings-table row; a row of
    several variables gives each its own of the comma-separated defaults, or the one."""
    out = []
    for doc in DOCS:
        section = ""
        for line in doc_text(doc).splitlines():
            if line.startswith("#"):
                section = line.lstrip("# ")
            m = re.match(r"\| (`OIL_\w+`(?:, `OIL_\w+`)*) \| ([^|]+) \|", line)
            if not m:
                continue
            names = re.findall(r"OIL_\w+", m.group(1))
            cells = m.group(2).split(", ") if len(names) > 1 else [m.group(2)]
            cells = cells * len(names) if len(cells) == 1 else cells
            for name, cell in zip(names, cells, strict=True):
                out.append((doc.name, section, name, cell))
    return out


def _code_defaults() -> dict[str, Any]:
    from server.settings import CellSettings, OrganicSettings, Settings

    out = {}
    for cls in (Settings, OrganicSettings, CellSettings):
        prefix = cls.model_config.get("env_prefix", "")
        for name, info in cls.model_fields.items():
            out[f"{prefix}{name}".upper()] = info.default
    return out


def _compose_defaults() -> dict[str, str]:
    text = (ROOT / "docker-compose.yml").read_text(encoding="utf-8")
    yaml.safe_load(text)  # a real compose file
    return dict(re.findall(r"\$\{(OIL_\w+):-([^}]*)\}", text))


def test_the_settings_tables_give_the_defaults_the_code_has() -> None:
    code, compose = _code_defaults(), _compose_defaults()
    rows = _table_defaults()
    assert len(rows) > 30
    wrong = []
    for doc, section, var, cell in rows:
        if section == "Docker":
            if "(required)" not in cell:
                want = compose[var]
                ok = _default_of(cell) in (want, _default_of(want))
            else:
                ok = var not in compose
        elif var in code:
            ok = _same(_default_of(cell), code[var])
        else:
            continue  # a row of measurements, not of defaults
        if not ok:
            wrong.append(f"{doc} ({section}): {var} = {cell.strip()}")
    assert not wrong, "\n".join(wrong)


def test_the_checks_catch_a_wrong_option_choice_variable_and_default():
    text = "`oil serve --bogus`; `oil routes build F --json x`\n```sh\noil import-floorplan F \\\n"
    text += "  --building B --format pdf\n```\n"
    assert _wrong_options(text) == [
        "oil serve --bogus",
        "oil import-floorplan --format pdf: not one of "
        "('auto', 'thesis-xml', 'geojson', 'mall', 'dxf')",
    ]
    assert "OIL_MAX_BODY_BYTE" not in _read_names() and "OIL_MAX_BODY_BYTES" in _read_names()
    assert not _same(_default_of("32 MiB"), _code_defaults()["OIL_MAX_BODY_BYTES"])
    assert _same(_default_of("`contrast`"), _code_defaults()["OIL_FILTER_METHOD"])
    assert _same(_default_of("1"), True) and not _same(_default_of("0"), True)
