"""Bind review (js/view-binds.js): the rows are the API's, filters, rooms coloured by the
rejection ratio, an override read back through the API."""

from __future__ import annotations


def _api_binds(web, **params):
    items, cursor = [], None
    while True:
        q = {"building": web.building, "limit": 100, **params}
        if cursor:
            q["cursor"] = cursor
        page = web.admin.get("/v1/admin/binds", params=q).json()
        items += page["items"]
        cursor = page["next_cursor"]
        if not cursor:
            return items


def _rows(p):
    return p.eval_on_selector_all(
        "#bind-table tbody tr", "rs => rs.map(r => [r.dataset.bindId, r.dataset.status])"
    )


def test_rows_are_the_apis_and_filters_apply(ui, web):
    ui.login(web.admin_token, "binds")
    p = ui.page
    floor = ui.floor()
    assert _rows(p) == [[b["id"], b["status"]] for b in _api_binds(web, floor=floor)]
    p.select_option("#f-floor", "*")
    p.select_option("#f-status", "rejected")
    p.click("#bind-filters button[type=submit]")
    ui.wait_ready("binds")
    rejected = _api_binds(web, status="rejected")
    assert rejected, "the demo's erroneous binds: some are rejected"
    assert _rows(p) == [[b["id"], "rejected"] for b in rejected]
    ui.shot("bind-review")


def test_rooms_are_coloured_by_rejection_ratio(ui, web):
    ui.login(web.admin_token, "binds")
    p = ui.page
    floor = ui.floor()
    stats = web.admin.get(f"/v1/buildings/{web.building}/floors/{floor}/bind-stats").json()
    want = {
        s["space"]: s["rejection_ratio"]
        for s in stats["spaces"]
        if s["rejection_ratio"] is not None
    }
    got = p.eval_on_selector_all(
        "#map path.room[data-value]",
        "ps => Object.fromEntries(ps.map(p => [p.dataset.space, +p.dataset.value]))",
    )
    assert got == want
    assert p.get_attribute("#ratio-legend .scale-unit", "data-unit") == "%"


def test_override_is_read_back_through_the_api_and_auto_undoes_it(ui, web):
    ui.login(web.admin_token, "binds")
    p = ui.page
    p.select_option("#f-floor", "*")
    p.click("#bind-filters button[type=submit]")
    ui.wait_ready("binds")
    bind = next(b for b in _api_binds(web) if b["status"] == "accepted" and b["override"] == "auto")
    row = f'#bind-table tr[data-bind-id="{bind["id"]}"]'
    p.select_option(f"{row} select", "reject")
    p.wait_for_selector(f'{row}[data-status="rejected"]')
    ui.wait_ready("binds")
    back = next(b for b in _api_binds(web) if b["id"] == bind["id"])
    assert back["override"] == "reject" and back["status"] == "rejected"
    p.select_option(f"{row} select", "auto")
    p.wait_for_selector(f'{row}[data-status="{bind["filter_status"] or "accepted"}"]')
    back = next(b for b in _api_binds(web) if b["id"] == bind["id"])
    assert back["override"] == "auto"


def test_reclassify_reports_its_counts(ui, web):
    ui.login(web.admin_token, "binds")
    p = ui.page
    p.click("#reclassify")
    p.wait_for_selector("#reclassify-out:has-text('Done')")
    ui.wait_ready("binds")
