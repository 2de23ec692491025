import json

import numpy as np

from oil.routes.build import build_route_network
from oil.routes.network import RouteNetwork
from tests.oil.routes.conftest import tower


def test_geojson_roundtrip_and_properties():
    net = build_route_network(tower(3))
    doc = json.loads(json.dumps(net.to_geojson()))
    assert doc["type"] == "FeatureCollection"
    nodes = [f for f in doc["features"] if f["properties"]["feature_type"] == "node"]
    edges = [f for f in doc["features"] if f["properties"]["feature_type"] == "edge"]
    assert len(nodes) == net.n_nodes and len(edges) == net.n_edges
    p = nodes[0]["properties"]
    assert {
        "space",
        "space_type",
        "category",
        "kind",
        "portal_class",
        "portal_kind",
        "door",
        "floor",
        "level",
    } <= set(p)
    e = edges[0]["properties"]
    assert {"source", "target", "length", "kind", "role", "direction", "floor_diff"} <= set(e)
    back = RouteNetwork.from_geojson(doc)
    assert back.equals(net)


def test_adjacency_and_components():
    net = build_route_network(tower(3))
    A = net.adjacency()
    assert A.shape == (net.n_nodes, net.n_nodes)
    assert (A != A.T).nnz == 0
    H = net.adjacency(("horizontal", "dual"))
    assert H.nnz < A.nnz
    assert net.components_per_floor() == {"L0": 1, "L1": 1, "L2": 1}
    assert len(np.unique(net.component_labels())) == 1
    s = net.summary()
    assert s["nodes"] == net.n_nodes and s["edges"] == net.n_edges


def test_unreachable_spaces_names_isolated_space():
    net = build_route_network(tower(2))
    assert net.unreachable_spaces(["L0-C", "L1-C", "ghost"]) == ["ghost"]


def test_wall_check_catches_an_edge_through_a_wall(three_rooms):
    """The quality check itself can fail: an edge R1 -> R2 straight through their wall."""
    from dataclasses import replace

    import pytest

    from tests.oil.routes.conftest import check_geometry

    net = build_route_network(three_rooms)
    a = int(np.flatnonzero((net.space == "R1") & (net.kind == "interior"))[0])
    b = int(np.flatnonzero((net.space == "R2") & (net.kind == "interior"))[0])
    bad = replace(
        net,
        edges=np.vstack([net.edges, [a, b]]),
        length=np.append(net.length, 1.0),
        edge_kind=np.append(net.edge_kind, "horizontal").astype(object),
        role=np.append(net.role, "intra").astype(object),
        direction=np.append(net.direction, "").astype(object),
        floor_diff=np.append(net.floor_diff, 0),
    )
    check_geometry(net, three_rooms)
    with pytest.raises(AssertionError, match="across spaces|wall"):
        check_geometry(bad, three_rooms)
    # a portal link from the corridor door node into R2 through R2's wall with R1
    door = int(
        np.flatnonzero(
            net.door & (net.other_space == "C") & (net.space == "R1")
            | net.door & (net.space == "C") & (net.other_space == "R1")
        )[0]
    )
    bad2 = replace(
        net,
        edges=np.vstack([net.edges, [door, b]]),
        length=np.append(net.length, 1.0),
        edge_kind=np.append(net.edge_kind, "horizontal").astype(object),
        role=np.append(net.role, "portal_link").astype(object),
        direction=np.append(net.direction, "").astype(object),
        floor_diff=np.append(net.floor_diff, 0),
    )
    with pytest.raises(AssertionError, match="wall"):
        check_geometry(bad2, three_rooms)
