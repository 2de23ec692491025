"""Route networks on mall floors: the synthetic floor and, when present, real floor F1."""

from __future__ import annotations

import json

import numpy as np
import pytest

from oil.datasets import ilc_site
from oil.floorplan.mall import load_mall_floor
from oil.routes.build import build_route_network
from tests.oil.floorplan.test_mall import mall_doc
from tests.oil.routes.conftest import check_geometry


def _unit_reachability(net, building):
    """Every accessible unit is in the component of a walkable polygon of its floor
    (horizontal edges only)."""
    lab = net.component_labels(("horizontal", "dual"))
    bad = []
    for f in building.floors:
        walk_comps = set(
            lab[
                np.isin(
                    net.space, [s.name for s in f.spaces if s.name.startswith(f"{f.name}/walk#")]
                )
            ]
        )
        for s in f.spaces:
            if not s.category.accessible or s.name.startswith(f"{f.name}/walk#"):
                continue
            comps = set(lab[net.space == s.name])
            if not comps & walk_comps:
                bad.append(s.name)
    return bad


def test_synthetic_mall_network():
    res = load_mall_floor(mall_doc(), floor_name="F1", level=1, width=100.0, height=100.0)
    b = res.building
    net = build_route_network(b)
    assert net.components_per_floor() == {"F1": 2}  # two outline parts, never bridged
    assert _unit_reachability(net, b) == []
    assert "F1/zhongkong" not in set(net.space.tolist())
    # the back room is reached through its door into shop A
    d = net.door & (net.space == "F1/B")
    assert d.sum() == 1 or (net.door & (net.other_space == "F1/B")).sum() == 1
    check_geometry(net, b)


site = ilc_site("site1")


@pytest.mark.data(site / "F1" / "geojson_map.json", site / "F1" / "floor_info.json")
def test_real_floor_f1_network(tmp_path):
    info = json.loads((site / "F1" / "floor_info.json").read_text())["map_info"]
    res = load_mall_floor(
        (site / "F1" / "geojson_map.json").read_bytes(),
        floor_name="F1",
        level=1,
        width=info["width"],
        height=info["height"],
    )
    b = res.building
    net = build_route_network(b)
    # F1's outline has two separate parts (the plan image shows two buildings)
    assert net.components_per_floor() == {"F1": 2}
    assert _unit_reachability(net, b) == []
    acc = [s.name for s in b.floors[0].spaces if s.category.accessible]
    assert net.unreachable_spaces(acc) == []
    assert net.metadata["links_without_visibility"] == 0
    check_geometry(net, b, eps=0.6)  # units overlap or leave gaps up to the 0.5 m tolerance
    from oil.routes.plot import plot_floor

    plot_floor(net, b.floors[0], tmp_path / "f1.png")
    assert (tmp_path / "f1.png").stat().st_size > 10_000
