"""Floor-plan import (js/view-import.js): a dry run shows the repair report and the binds
that would be orphaned, stores nothing; then the commit."""

from __future__ import annotations

import json


def _plan_file(tmp_path, name, plan):
    from oil.floorplan.geojson import dump_geojson

    path = tmp_path / f"{name}.geojson"
    path.write_text(json.dumps(dump_geojson(plan)))
    return path


def test_dry_run_then_commit_a_new_building(ui, web, tmp_path):
    from oil.sim.building import generate_office_building

    name = "Web Import Annex"
    plan = generate_office_building(seed=5, floors=1, rooms_per_side=2, name=name)
    ui.login(web.admin_token, "import")
    p = ui.page
    p.fill("#i-building", name)
    p.set_input_files("#i-file", str(_plan_file(tmp_path, "annex", plan)))
    assert p.is_disabled("#i-commit")
    p.click("#i-dry")
    p.wait_for_selector('.import-summary[data-dry-run="true"]')
    assert "plan version 1" in p.inner_text(".import-summary")
    assert "No bind would be orphaned" in p.inner_text("#import-result")
    assert web.admin.get(f"/v1/buildings/{name}").status_code == 404  # nothing stored
    ui.shot("floorplan-import")
    p.click("#i-commit")
    p.wait_for_selector('.import-summary[data-dry-run="false"]')
    ui.wait_ready("import")
    b = web.admin.get(f"/v1/buildings/{name}").json()
    assert b["plan_version"] == 1 and b["space_count"] == sum(len(f.spaces) for f in plan.floors)
    assert name in p.eval_on_selector_all("#building option", "os => os.map(o => o.value)")


def test_dry_run_lists_the_binds_a_plan_would_orphan(ui, web, tmp_path):
    doc = web.admin.get(f"/v1/buildings/{web.building}/floorplan").json()
    binds = web.admin.get("/v1/admin/binds", params={"building": web.building, "limit": 500})
    gone = binds.json()["items"][0]["space"]
    doc["features"] = [
        f
        for f in doc["features"]
        if f["properties"].get("name") != gone
        and gone not in (f["properties"].get("source"), f["properties"].get("target"))
    ]
    path = tmp_path / "smaller.geojson"
    path.write_text(json.dumps(doc))
    before = web.admin.get(f"/v1/buildings/{web.building}").json()["plan_version"]
    ui.login(web.admin_token, "import")
    p = ui.page
    p.fill("#i-building", web.building)
    p.set_input_files("#i-file", str(path))
    p.click("#i-dry")
    p.wait_for_selector('.import-summary[data-dry-run="true"]')
    listed = p.eval_on_selector_all(".orphans li", "ls => ls.map(l => l.dataset.bindId)")
    params = {"building": web.building, "space": gone, "limit": 500}
    want = web.admin.get("/v1/admin/binds", params=params).json()["items"]
    assert listed and sorted(listed) == sorted(b["id"] for b in want)
    assert web.admin.get(f"/v1/buildings/{web.building}").json()["plan_version"] == before


def test_an_emptied_units_field_sends_auto(ui, web, tmp_path):
    """The units field defaults to 'auto'; emptied, it must mean the same, not metres."""
    from oil.sim.building import generate_office_building

    name = "Web Import Units"
    plan = generate_office_building(seed=6, floors=1, rooms_per_side=2, name=name)
    ui.login(web.admin_token, "import")
    p = ui.page
    p.fill("#i-building", name)
    p.set_input_files("#i-file", str(_plan_file(tmp_path, "units", plan)))
    p.fill("#i-units", "")
    with p.expect_request(lambda r: r.method == "POST" and "/floorplan" in r.url) as sent:
        p.click("#i-dry")
    p.wait_for_selector('.import-summary[data-dry-run="true"]')
    assert "units=auto" in sent.value.url
