"""The SDK quickstart (examples/sdk_quickstart.py) runs against the in-process app."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from tests.server import conftest as _server_fixtures

imported = _server_fixtures.imported

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "sdk_quickstart.py"


def test_quickstart_binds_prefetches_and_localizes(imported, oil_client, user_token, tmp_path):
    spec = importlib.util.spec_from_file_location("sdk_quickstart", EXAMPLE)
    assert spec is not None and spec.loader is not None
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    result = example.quickstart(oil_client(user_token), cache=tmp_path)
    # tiny's first room on floor 1 is 1-A; the one bind made it the only fingerprinted space.
    assert (result.building, result.floor, result.space) == ("tiny", "1", "1-A")
    assert result.probability == 1.0 and not result.unknown
    assert result.region is not None and result.region.site == "1-A"
