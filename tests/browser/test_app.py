"""The page shell (js/app.js): login through the form, 401 back to the login form, admin
views hidden for a user token, the floor switcher (top floor on top; click and keyboard)."""

from __future__ import annotations


def _floors(web):
    floors = web.user.get(f"/v1/buildings/{web.building}/floors").json()
    return [f["name"] for f in sorted(floors, key=lambda f: -f["level"])]


def test_no_token_shows_the_login_form_and_an_unknown_token_is_refused(ui):
    p = ui.page
    p.goto(f"{ui.web.base_url}/ui/")
    p.wait_for_selector('#app[data-ready="login"]')
    assert p.is_visible("#login-form") and not p.is_visible("#workspace")
    ui.guard.allowed.append("401")  # the browser logs the refused request
    p.fill("#token", "oil_not-a-token")
    p.click("#login-form button[type=submit]")
    p.wait_for_selector("#login-error:has-text('not accepted')")
    assert p.is_visible("#login-form")
    assert p.evaluate("sessionStorage.getItem('oil.token')") is None
    assert p.context.cookies() == []


def test_a_401_during_use_shows_the_login_form(ui, web):
    ui.login(web.user_token)
    p = ui.page
    ui.guard.allowed.append("401")
    p.evaluate("sessionStorage.setItem('oil.token', 'oil_revoked')")
    p.select_option("#layer", "coverage")  # any request now carries the bad token
    p.wait_for_selector('#app[data-ready="login"]')
    assert p.is_visible("#login-form") and p.is_hidden("#workspace")
    assert "401" in p.inner_text("#login-error")


def test_admin_views_hidden_for_a_user_token(ui, web):
    ui.login(web.user_token)
    p = ui.page
    assert p.is_visible('#nav a[data-view="map"]') and p.is_visible('#nav a[data-view="live"]')
    assert p.is_hidden('#nav a[data-view="binds"]') and p.is_hidden('#nav a[data-view="import"]')
    p.goto(f"{web.base_url}/ui/#/binds")  # typed by hand: the map instead
    ui.wait_ready("map")
    assert p.is_hidden('[data-panel="binds"]') and p.is_hidden('[data-panel="import"]')
    assert p.get_attribute("#app", "data-view") == "map"
    assert p.inner_text("#who") == "web-user (user)"


def test_admin_sees_every_view(ui, web):
    ui.login(web.admin_token)
    for view in ("map", "binds", "import", "live"):
        assert ui.page.is_visible(f'#nav a[data-view="{view}"]')
    assert ui.page.evaluate("sessionStorage.getItem('oil.token')") == web.admin_token


def test_floor_switcher_top_floor_on_top_click_and_keyboard(ui, web):
    ui.login(web.user_token)
    p = ui.page
    names = _floors(web)
    assert len(names) >= 2
    shown = p.eval_on_selector_all("#floor-list [role=radio]", "bs => bs.map(b => b.dataset.floor)")
    assert shown == names  # top floor first
    assert ui.floor() == names[-1]  # the map opens on the lowest floor
    p.click(f'#floor-list [data-floor="{names[0]}"]')
    ui.wait_ready("map", names[0])
    assert p.get_attribute(f'#floor-list [data-floor="{names[0]}"]', "aria-checked") == "true"
    p.focus(f'#floor-list [data-floor="{names[0]}"]')
    p.keyboard.press("ArrowDown")
    ui.wait_ready("map", names[1])
    assert p.evaluate("document.activeElement.dataset.floor") == names[1]
    p.keyboard.press("ArrowUp")
    ui.wait_ready("map", names[0])
    p.click("#map-title")  # away from the switcher: Page Down still changes floor
    p.keyboard.press("PageDown")
    ui.wait_ready("map", names[1])
