import json

from click.testing import CliRunner

from cli.main import cli


def test_routes_build_thesis_xml(tmp_path):
    from oil.floorplan.thesis_xml import dump_thesis_xml
    from oil.sim.building import generate_office_building

    xml = tmp_path / "b.xml"
    data = dump_thesis_xml(generate_office_building(seed=1, floors=2))
    xml.write_bytes(data if isinstance(data, bytes) else data.encode())
    out, geo, png = tmp_path / "r.json", tmp_path / "net.geojson", tmp_path / "png"
    r = CliRunner().invoke(cli, ["routes", "build", str(xml), "--json", str(out),
                                 "--geojson", str(geo), "--png", str(png)])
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
    r = CliRunner().invoke(cli, ["routes", "build", str(p), "--json", str(out), "--png",
                                 str(tmp_path / "png")])
    assert r.exit_code == 0, r.output
    s = json.loads(out.read_text())
    assert s["unreachable_spaces"] == [] and s["components"] == {"F1": 1}
    assert (tmp_path / "png" / "routes_F1.png").is_file()
