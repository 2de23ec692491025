import json
import re

import httpx
import pytest
from click.testing import CliRunner

from cli.main import cli


def test_routes_build_thesis_xml(tmp_path):
    from oil.floorplan.thesis_xml import dump_thesis_xml
    from oil.sim.building import generate_office_building

    xml = tmp_path / "b.xml"
    data = dump_thesis_xml(generate_office_building(seed=1, floors=2))
    xml.write_bytes(data if isinstance(data, bytes) else data.encode())
    out, geo, png = tmp_path / "r.json", tmp_path / "net.geojson", tmp_path / "png"
    r = CliRunner().invoke(
        cli,
        ["routes", "build", str(xml), "--json", str(out), "--geojson", str(geo), "--png", str(png)],
    )
    assert r.exit_code == 0, r.output
    assert "nodes" in r.output and "component" in r.output
    s = json.loads(out.read_text())
    assert {"floors", "nodes", "edges", "components", "unreachable_spaces", "build_s"} <= set(s)
    assert s["unreachable_spaces"] == []
    assert set(s["components"].values()) == {1}
    assert len(list(png.glob("*.png"))) == 2
    assert json.loads(geo.read_text())["type"] == "FeatureCollection"


def test_routes_build_bad_input(tmp_path):
    bad = tmp_path / "x.json"
    bad.write_text("{not json")
    r = CliRunner().invoke(cli, ["routes", "build", str(bad)])
    assert r.exit_code != 0
    assert "Traceback" not in r.output
    d = tmp_path / "empty"
    d.mkdir()
    r = CliRunner().invoke(cli, ["routes", "build", str(d)])
    assert r.exit_code == 2 and "not a mall site" in r.output


def test_routes_build_dxf(tmp_path):
    from tests.oil.floorplan.test_dxf import office_doc

    p = tmp_path / "plan.dxf"
    office_doc().saveas(p)
    out = tmp_path / "r.json"
    r = CliRunner().invoke(
        cli, ["routes", "build", str(p), "--json", str(out), "--png", str(tmp_path / "png")]
    )
    assert r.exit_code == 0, r.output
    s = json.loads(out.read_text())
    assert s["unreachable_spaces"] == [] and s["components"] == {"F1": 1}
    assert (tmp_path / "png" / "routes_F1.png").is_file()


def _spaces_doc(floor):
    """A floor's spaces as ``GET .../floors/{f}/spaces`` serves them."""
    return {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "geometry": s.polygon.__geo_interface__,
                "properties": {
                    "name": s.name,
                    "type_code": s.type_code,
                    "category": s.category.value,
                    "centroid": list(s.centroid),
                },
            }
            for s in floor.spaces
        ],
    }


def _fake_server(b, net, seen):
    """An HTTP handler serving building ``tower`` (``b``, its network ``net``); each request's
    path and authorization header is appended to ``seen``."""
    import httpx

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append((request.url.path, request.headers.get("authorization")))
        path = request.url.path
        if path == "/v1/buildings/tower":
            floors = [
                {"name": f.name, "level": f.level, "elevation": f.elevation} for f in b.floors
            ]
            return httpx.Response(200, json={"name": "tower", "floors": floors})
        for f in b.floors:
            if path == f"/v1/buildings/tower/floors/{f.name}/spaces":
                return httpx.Response(200, json=_spaces_doc(f))
        if path == "/v1/buildings/tower/routes":
            doc = net.to_geojson()
            doc["properties"] = {"build_s": 0.01, "plan_version": 1}
            return httpx.Response(200, json=doc)
        return httpx.Response(404, json={"detail": "no such building"})

    return handler


def test_routes_build_from_server(monkeypatch, tmp_path):
    """--building reads floors, spaces and the stored network over plain HTTP."""
    import httpx

    import cli.routes as cr
    from oil.routes.build import build_route_network
    from tests.oil.routes.conftest import tower

    b = tower(2)
    net = build_route_network(b)
    seen = []

    handler = _fake_server(b, net, seen)
    monkeypatch.setattr(
        cr,
        "http_client",
        lambda server, token: httpx.Client(
            base_url=server,
            transport=httpx.MockTransport(handler),
            headers={"Authorization": f"Bearer {token}"},
        ),
    )
    out = tmp_path / "r.json"
    r = CliRunner().invoke(
        cli,
        [
            "routes",
            "build",
            "--building",
            "tower",
            "--server",
            "http://oil.test",
            "--token",
            "t0k",
            "--json",
            str(out),
            "--png",
            str(tmp_path / "png"),
        ],
    )
    assert r.exit_code == 0, r.output
    s = json.loads(out.read_text())
    assert s["nodes"] == net.n_nodes and s["components"] == {"L0": 1, "L1": 1}
    assert all(auth == "Bearer t0k" for _, auth in seen)
    assert len(list((tmp_path / "png").glob("*.png"))) == 2
    r = CliRunner().invoke(
        cli, ["routes", "build", "--building", "nope", "--server", "http://oil.test"]
    )
    assert r.exit_code == 1 and "HTTP 404" in r.output and "Traceback" not in r.output
    r = CliRunner().invoke(cli, ["routes", "build"])
    assert r.exit_code == 2


def test_routes_build_from_the_real_app(
    monkeypatch, tmp_path, app_client, admin_token, user_token, auth, tiny_building
):
    """End to end: import through the admin API, then read with --building."""
    import cli.routes as cr
    from oil.floorplan.geojson import dumps_geojson

    r = app_client.post(
        "/v1/admin/buildings/tiny/floorplan",
        content=dumps_geojson(tiny_building),
        headers={**auth(admin_token), "Content-Type": "application/geo+json"},
    )
    assert r.status_code == 200, r.text
    app_client.headers.update(auth(user_token))
    monkeypatch.setattr(cr, "http_client", lambda server, token: app_client)
    out = tmp_path / "r.json"
    res = CliRunner().invoke(cli, ["routes", "build", "--building", "tiny", "--json", str(out)])
    assert res.exit_code == 0, res.output  # a 404 here: the import stored no route network
    s = json.loads(out.read_text())
    assert s["nodes"] > 0
    assert s["unreachable_spaces"] == ["2-HALL"]  # the fixture gives the hall no portal


@pytest.mark.parametrize(
    ("answer", "message"),
    [
        (
            lambda: httpx.Response(200, html="<html>Sign in</html>"),
            "200 with a body that is not JSON",
        ),
        (lambda: httpx.Response(200, json=[1, 2]), "a building the command cannot read"),
        (lambda: httpx.Response(500, json=[1]), "HTTP 500: \\[1\\]"),
        (lambda: httpx.Response(302, headers={"Location": "http://portal/login"}), "redirect to"),
    ],
)
def test_routes_build_behind_a_portal_or_another_server_is_one_line(monkeypatch, answer, message):
    # a portal's 200 page was a json.JSONDecodeError traceback, JSON of another shape (or
    # a 5xx with a list body) an AttributeError
    import cli.routes as cr

    client = httpx.Client(base_url="http://x", transport=httpx.MockTransport(lambda r: answer()))
    monkeypatch.setattr(cr, "http_client", lambda server, token: client)
    res = CliRunner().invoke(
        cli, ["routes", "build", "--building", "tower", "--server", "http://x"]
    )
    assert res.exit_code == 1 and isinstance(res.exception, SystemExit), res.output
    assert re.search(message, res.output.splitlines()[-1]), res.output
