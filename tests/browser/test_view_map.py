"""The map view (js/view-map.js, js/floormap.js): rooms, coverage legend, a known room's
fill, the Voronoi cell of a selected room, route edges, the access-point layer."""

from __future__ import annotations

BOUND, NODATA, NO_VALUE = "#009E73", "#E69F00", "#f2f2f2"


def _floor_with_binds(web):
    """A floor of the demo building with bound rooms, and its coverage document."""
    for f in web.user.get(f"/v1/buildings/{web.building}/floors").json():
        cov = web.user.get(f"/v1/buildings/{web.building}/floors/{f['name']}/coverage").json()
        if cov["bound"] and cov["bound"] < cov["spaces"]:
            return f["name"], cov
    raise AssertionError("the demo bound no floor partially")


def _rooms(page):
    return page.eval_on_selector_all(
        "#map path.room",
        "ps => Object.fromEntries(ps.map(p => [p.dataset.space, p.getAttribute('fill')]))",
    )


def test_rooms_legend_and_fill_follow_the_api(ui, web):
    floor, cov = _floor_with_binds(web)
    ui.login(web.user_token)
    p = ui.page
    p.click(f'#floor-list [data-floor="{floor}"]')
    ui.wait_ready("map", floor)
    spaces = web.user.get(f"/v1/buildings/{web.building}/floors/{floor}/spaces").json()
    rooms = _rooms(p)
    assert sorted(rooms) == sorted(f["properties"]["name"] for f in spaces["features"])
    count = {
        k: int(p.inner_text(f'#legend li[data-key="{k}"] .count'))
        for k in ("bound", "nodata", "unlocalizable")
    }
    assert count == {
        "bound": cov["bound"],
        "nodata": cov["spaces"] - cov["bound"],
        "unlocalizable": len(spaces["features"]) - cov["spaces"],
    }
    site = cov["cells"][0]["site"]
    assert rooms[site] == BOUND
    unbound = next(
        n for n, s in cov["site_of"].items() if n not in {c["site"] for c in cov["cells"]}
    )
    assert rooms[unbound] == NODATA
    # the room table is the non-visual alternative: one row per room
    assert p.locator("#room-table tbody tr").count() == len(rooms)
    ui.shot("map-coverage")


def test_selecting_a_room_shows_its_voronoi_cell_and_nearest_bound_room(ui, web):
    floor, cov = _floor_with_binds(web)
    cell = max(cov["cells"], key=lambda c: c["n"])
    room = cell["unbound"][0] if cell["unbound"] else cell["site"]
    ui.login(web.user_token)
    p = ui.page
    p.click(f'#floor-list [data-floor="{floor}"]')
    ui.wait_ready("map", floor)
    p.click(f'#room-table tr[data-space="{room}"] button')
    in_cell = p.eval_on_selector_all("#map path[data-cell]", "ps => ps.map(p => p.dataset.space)")
    assert sorted(in_cell) == sorted([cell["site"], *cell["unbound"]])
    assert p.get_attribute("#map path[data-site]", "data-space") == cell["site"]
    assert p.get_attribute("#map path[data-selected]", "data-space") == room
    assert p.get_attribute("#selection p", "data-site") == cell["site"]
    assert cell["site"] in p.inner_text("#selection")


def test_route_edges_scale_bar_and_cursor_readout(ui, web):
    ui.login(web.user_token)
    p = ui.page
    floor = ui.floor()
    doc = web.user.get(f"/v1/buildings/{web.building}/routes", params={"floor": floor}).json()
    edges = {f["id"] for f in doc["features"] if f["geometry"]["type"] == "LineString"}
    drawn = p.eval_on_selector_all("#map path.route-edge", "ps => ps.map(p => p.dataset.edge)")
    assert edges and set(drawn) == edges and len(drawn) == len(edges)
    p.uncheck("#show-routes")
    ui.wait_ready("map")
    assert p.locator("#map path.route-edge").count() == 0
    assert p.inner_text(".leaflet-control-scale-line").strip().endswith("m")
    box = p.locator("#map").bounding_box()
    p.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    assert p.inner_text("#cursor-readout").startswith("x ") and " m, y " in p.inner_text(
        "#cursor-readout"
    )


def test_access_point_layer_colours_exactly_the_rooms_that_hold_it(ui, web):
    floor, _ = _floor_with_binds(web)
    ui.login(web.user_token)
    p = ui.page
    p.click(f'#floor-list [data-floor="{floor}"]')
    ui.wait_ready("map", floor)
    p.select_option("#layer", "ap")
    ui.wait_ready("map", floor)
    options = p.eval_on_selector_all("#bssid option", "os => os.map(o => o.value)")
    assert options
    bssid = options[min(1, len(options) - 1)]
    p.select_option("#bssid", bssid)
    ui.wait_ready("map", floor)
    fp = web.user.get("/v1/fingerprints", params={"building": web.building, "floor": floor}).json()
    holding = {s["id"] for s in fp["spaces"] if bssid in s["aps"]}
    valued = p.eval_on_selector_all(
        "#map path.room[data-value]", "ps => ps.map(p => p.dataset.space)"
    )
    assert holding and set(valued) == holding
    rooms = _rooms(p)
    assert all((rooms[n] != NO_VALUE) == (n in holding) for n in rooms)
    assert p.get_attribute("#legend .scale-unit", "data-unit") == "dBm"
    assert p.locator("#legend .scale-ticks span").count() == 9
    ui.shot("map-access-point")
    p.check('input[name="ap-metric"][value="detection_rate"]')
    ui.wait_ready("map", floor)
    assert p.get_attribute("#legend .scale-unit", "data-unit") == "%"
    values = p.eval_on_selector_all(
        "#map path.room[data-value]", "ps => ps.map(p => +p.dataset.value)"
    )
    assert values and all(0 <= v <= 1 for v in values)
