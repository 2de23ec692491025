"""The SDK as the documents describe it: every method of the surface tables of docs/sdk.md
exists with the options named there, every SDK call in the README's and docs/sdk.md's code
blocks exists, and no document names the first SDK's removed names as the current API."""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import pytest

from client import DeviceTracker, OilClient, OilDevice

ROOT = Path(__file__).resolve().parents[2]
SDK_MD = (ROOT / "docs" / "sdk.md").read_text(encoding="utf-8")
# what the names in the documents' code blocks stand for
RECEIVERS = {"oil": OilClient, "device": OilDevice, "walk": DeviceTracker}


def _table(cls: type) -> str:
    return SDK_MD.split(f"| `{cls.__name__}` |", 1)[1].split("\n\n", 1)[0]


@pytest.mark.parametrize("cls", [OilClient, OilDevice])
def test_the_surface_tables_name_existing_methods_and_options(cls):
    rows = re.findall(r"`(\w+)\(([^)]*)\)`", _table(cls))
    assert len(rows) > 10
    for name, args in rows:
        method = getattr(cls, name, None)
        assert callable(method), f"docs/sdk.md lists {cls.__name__}.{name}, which is missing"
        params = inspect.signature(method).parameters
        named = [a.strip().split("=")[0] for a in args.split(",") if a.strip() not in ("", "*")]
        # positional arguments are abbreviated (b, f); options are spelled out
        options = [a for a in named if len(a) > 1]
        for option in options:
            assert option in params, f"{cls.__name__}.{name}: no option {option!r}"


@pytest.mark.parametrize("doc", ["README.md", "docs/sdk.md", "docs/server.md"])
def test_the_sdk_calls_in_code_blocks_exist(doc):
    text = (ROOT / doc).read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    calls = {(r, a) for b in blocks for r, a in re.findall(r"\b(oil|device|walk)\.(\w+)", b)}
    for receiver, attribute in sorted(calls):
        assert hasattr(RECEIVERS[receiver], attribute), f"{doc}: {receiver}.{attribute}"


def test_no_document_describes_the_removed_sdk_names_as_current():
    # The first SDK's names survive only in the sentences that say what replaced them.
    removed = re.compile(r"`(get_bind|spaces_geojson|use_cache|TransportError|DeviceMixin)\b")
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if removed.search(line) and not re.search(r"→|renamed|moved|is `|gone|first SDK", line):
                raise AssertionError(f"{path.name}:{i}: {line.strip()}")
