"""The SDK as the documents describe it: every method of the surface tables of docs/sdk.md
exists with the options named there, every SDK call in the README's and docs/sdk.md's code
blocks exists, those code blocks run as written against the in-process app (the tiny
building standing in for the README's building 32), and no document names the first SDK's
removed names as the current API."""

from __future__ import annotations

import inspect
import re
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest

from client import DeviceTracker, OilClient, OilDevice, Reading, Scan
from oil.motion.segmentation import UnitMotion
from tests.client.conftest import offline_client
from tests.server import conftest as _server_fixtures

imported = _server_fixtures.imported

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


def _python_blocks(doc: str) -> list[str]:
    text = (ROOT / doc).read_text(encoding="utf-8")
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


@pytest.fixture
def doc_namespace(imported, app_client, user_token, monkeypatch, tmp_path):
    """What the documents' code blocks take as given, against the in-process app with the
    tiny building: ``TOKEN``, ``start``, ``end``, ``scans`` (what a phone in 1-A heard),
    ``scan``/``heard`` (one more such scan), ``motions``; ``OilClient`` (also as the
    blocks import it from ``client``) ignores ``base_url`` and talks to the app."""
    import client

    transport = app_client._transport

    class InProcessClient(OilClient):
        def __init__(self, **kwargs):
            super().__init__(**{**kwargs, "transport": transport})

    monkeypatch.setattr(client, "OilClient", InProcessClient)
    heard = {f"aa:bb:cc:00:00:{a:02x}": v for a, v in {1: -45.0, 2: -70.0, 3: -85.0}.items()}
    start = datetime.now(UTC) - timedelta(minutes=1)
    scans = [
        Scan(
            start + timedelta(seconds=5 * i), tuple(Reading(b, v + i % 2) for b, v in heard.items())
        )
        for i in range(3)
    ]
    return {
        "TOKEN": user_token,
        "start": start,
        "end": scans[-1].timestamp,
        "scans": scans,
        "scan": heard,
        "heard": heard,
        "motions": [UnitMotion("Standing,Straight,Flat", 0.0, 2.0, "Straight")],
        "cache": tmp_path / "cache",
    }


def _run(block: str, namespace: dict, **replace: str) -> dict:
    """Run one code block as written, but for the literal replacements named."""
    for old, new in replace.items():
        assert old in block, f"the block no longer holds {old!r}"
        block = block.replace(old, new)
    exec(compile(block, "<doc block>", "exec"), namespace)  # noqa: S102 - the docs' own code
    return namespace


def test_the_readme_sdk_example_runs_against_the_app(doc_namespace):
    (block,) = _python_blocks("README.md")
    cache = repr(str(doc_namespace["cache"]))
    ns = _run(
        block, doc_namespace, **{'"32-G825"': '"1-A"', '"32"': '"tiny"', '"~/.cache/oil"': cache}
    )
    assert ns["bind"].space == "1-A"
    assert (ns["result"].building, ns["result"].space) == ("tiny", "1-A")
    assert ns["walk"].current.space == "1-A"
    assert ns["walk"].trajectory().to_geojson()["type"] == "FeatureCollection"


def test_the_sdk_page_examples_run_against_the_app(doc_namespace):
    import client

    quick, positions, tokens, resend, clock = _python_blocks("docs/sdk.md")
    cache = repr(str(doc_namespace["cache"]))
    ns = _run(quick, doc_namespace, **{'"~/.cache/oil-demo"': cache})
    assert ns["bind"].space == ns["room"].name == "1-A"
    assert ns["result"].space == "1-A" and ns["report"].fetched
    # the later blocks go on with an open client and its device
    oil = client.OilClient(base_url="http://testserver", token=ns["TOKEN"])
    ns |= {"oil": oil, "device": OilDevice(oil, cache=ns["cache"]), "client": client}
    _run(positions, ns)
    assert ns["res"].space == "1-A"
    signed_out = []
    ns |= {"fetch_new_token": lambda: ns["TOKEN"], "sign_out": lambda: signed_out.append(1)}
    ns |= {n: getattr(client, n) for n in ("TokenExpiredError", "AuthenticationError")}
    _run(tokens, ns)
    assert ns["me"].role == "user" and not signed_out
    oil.set_token("oil_unknown0_" + "x" * 43)  # revoked or never known
    _run(tokens, ns)
    assert signed_out == [1]
    oil.set_token(ns["TOKEN"])
    ns |= {"oil": offline_client(ns["TOKEN"]), "NoResponseError": client.NoResponseError}
    _run(resend, ns)
    assert set(ns["later"]) == {"bind_id", "scan_ids"} and len(ns["later"]["scan_ids"]) == 3
    _run(clock, ns)
    assert ns["device"].clock_offset == -7200.0
    ns["device"].close()
    oil.close()
