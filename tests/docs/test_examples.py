"""The library examples of docs/floorplans.md and docs/routes.md run as written: the
floor-plan entry point on the thesis-format fixture (building 32, in feet), the route
network builder on the plan it returns."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "tests" / "oil" / "floorplan" / "fixtures" / "figure_7_1.xml"


def _python_blocks(doc: str) -> list[str]:
    text = (ROOT / doc).read_text(encoding="utf-8")
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def _run(block: str, namespace: dict) -> dict:
    exec(compile(block, "<doc block>", "exec"), namespace)  # noqa: S102 - the docs' own code
    return namespace


def test_the_floorplan_and_route_examples_run():
    (plan,) = _python_blocks("docs/floorplans.md")
    ns = _run(plan, {"data": FIXTURE.read_bytes()})
    res = ns["res"]
    assert res.building.name == "32" and len(res.building.floors) == 2
    assert set(res.counts()) == {"repaired", "warning", "error"}
    (routes,) = _python_blocks("docs/routes.md")
    ns = _run(routes, {"building": res.building})
    net, thesis = ns["net"], ns["thesis"]
    assert net.to_geojson()["type"] == "FeatureCollection"
    # densified (the default) has more nodes than the thesis's plain construction
    assert net.adjacency().shape[0] > thesis.adjacency().shape[0] > 0
    assert net.components_per_floor() == {"32-2": 1, "32-3": 1}
