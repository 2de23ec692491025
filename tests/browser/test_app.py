"""The page shell (js/app.js): login through the form, 401 back to the login form (an
expired token said apart from an unknown one), admin views hidden for a user token, the
floor switcher (top floor on top; click and keyboard)."""

from __future__ import annotations

from datetime import timedelta

from sqlalchemy import update

from server.auth import create_token
from server.model_base import utcnow
from server.models import ApiTokenRow


def _token(web, name: str, **kw) -> str:
    with web.sessionmaker() as s:
        return create_token(s, name=name, role="user", **kw).token


def _expire(web, token: str) -> None:
    """End ``token``'s lifetime now, as time passing would."""
    with web.sessionmaker() as s:
        token_id = token.split("_")[1]
        s.execute(
            update(ApiTokenRow)
            .where(ApiTokenRow.token_id == token_id)
            .values(expires_at=utcnow() - timedelta(seconds=1))
        )
        s.commit()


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
    assert "expired" not in p.inner_text("#login-error")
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
    assert "expired" not in p.inner_text("#login-error")  # unknown or revoked: not told which


def test_an_expired_token_is_told_apart_at_login(ui, web):
    p = ui.page
    expired = _token(
        web, "web-expired", expires_in=timedelta(hours=1), now=utcnow() - timedelta(hours=2)
    )
    p.goto(f"{web.base_url}/ui/")
    p.wait_for_selector('#app[data-ready="login"]')
    ui.guard.allowed.append("401")
    p.fill("#token", expired)
    p.click("#login-form button[type=submit]")
    p.wait_for_selector("#login-error:has-text('expired')")
    text = p.inner_text("#login-error")
    assert "ask an administrator for a new one" in text and "not accepted" not in text
    assert p.is_visible("#login-form") and p.is_hidden("#workspace")
    assert p.evaluate("sessionStorage.getItem('oil.token')") is None


def test_a_token_expiring_during_use_says_so(ui, web):
    token = _token(web, "web-expiring", expires_in=timedelta(hours=1))
    ui.login(token)
    p = ui.page
    ui.guard.allowed.append("401")
    _expire(web, token)
    p.select_option("#layer", "coverage")  # the next request meets the expired token
    p.wait_for_selector('#app[data-ready="login"]')
    text = p.inner_text("#login-error")
    assert "expired" in text and "401" in text and "ask an administrator" in text
    assert "did not accept" not in text
    assert p.is_hidden("#workspace")
    assert p.evaluate("sessionStorage.getItem('oil.token')") is None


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
