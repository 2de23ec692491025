"""The web map in a real browser: Debian's Chromium driven by Playwright (no browser
download, ever), against one OIL server per session on 127.0.0.1 (an ephemeral port),
seeded by the demo's steps (the sample building, simulated binds with known erroneous ones).

Without /usr/bin/chromium (or without Playwright) the tests skip with the reason; under
``CI=true`` they fail instead (``.ci/run`` installs Chromium when it is missing).

Every page a test opens through :func:`open_ui` is guarded: a request to another origin is
refused and recorded, console errors and CSP violations are recorded, and at the end of the
test the vendored axe-core runs on the page; any of them fails the test
(serious or critical axe violations only).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import pytest

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
AXE = Path(__file__).parent / "vendor/axe-core/axe.min.js"
SHOTS = os.environ.get("OIL_SCREENSHOTS")  # make screenshots: a folder for the PNGs


def _unavailable() -> str | None:
    if not CHROMIUM.exists():
        return f"{CHROMIUM} is missing (apt-get install -y --no-install-recommends chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed (the dev extra pins it)"
    return None


def _ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


def pytest_collection_modifyitems(config, items):
    reason = _unavailable()
    if reason is None or _ci():
        return
    here = Path(__file__).parent
    for item in items:
        if here in Path(item.fspath).parents:
            item.add_marker(pytest.mark.skip(reason=reason))


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    # under CI=true a missing browser fails each test before any fixture tries to launch it
    here = Path(__file__).parent
    if _ci() and here in Path(item.fspath).parents and (reason := _unavailable()):
        pytest.fail(f"CI=true but the browser tests cannot run: {reason}")


# ----------------------------------------------------------------- the server


@dataclass
class Web:
    base_url: str
    admin_token: str
    user_token: str
    building: str
    summary: Any
    admin: httpx.Client = field(repr=False)
    user: httpx.Client = field(repr=False)
    sessionmaker: Any = field(repr=False)  # the server's database, for tokens made by tests


@pytest.fixture(scope="session")
def web() -> Iterator[Web]:
    """One server for the session: SQLite in a temporary folder, the demo's data."""
    from cli.demo import run_demo_steps, start_server
    from client import OilClient
    from server.auth import create_token
    from server.db import migrate
    from server.main import create_app
    from server.settings import Settings

    with tempfile.TemporaryDirectory(prefix="oil-web-") as tmp:
        url = f"sqlite:///{tmp}/web.db"
        migrate(url)
        app = create_app(Settings(database_url=url, migrate_on_start=False))
        with app.state.sessionmaker() as s:
            admin_token = create_token(s, name="web-admin", role="admin").token
            user_token = create_token(s, name="web-user", role="user").token
        server, thread, base = start_server(app, "127.0.0.1", 0)
        try:
            with (
                OilClient(base_url=base, token=admin_token) as a,
                OilClient(
                    base_url=base, token=user_token, device_id="web-phone", device_model="sim"
                ) as u,
            ):
                summary = run_demo_steps(a, u, seed=0, n_binds=30)
            with (
                httpx.Client(base_url=base, headers=_bearer(admin_token), timeout=30) as admin,
                httpx.Client(base_url=base, headers=_bearer(user_token), timeout=30) as user,
            ):
                yield Web(
                    base,
                    admin_token,
                    user_token,
                    summary.building,
                    summary,
                    admin,
                    user,
                    app.state.sessionmaker,
                )
        finally:
            server.should_exit = True
            thread.join(10)


def _bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


# ----------------------------------------------------------------- the browser


# Playwright's sync API keeps an event loop running on the main thread while it is started;
# asyncio.run() there would then fail for every later test of the worker. So Playwright, the
# browser type and the browser live for this package only (pytest-playwright makes them
# session fixtures; these override them): stopped before the worker moves on.


@pytest.fixture(scope="package")
def playwright():
    from playwright.sync_api import sync_playwright

    pw = sync_playwright().start()
    yield pw
    pw.stop()


@pytest.fixture(scope="package")
def browser_type(playwright, browser_name):
    return getattr(playwright, browser_name)


@pytest.fixture(scope="package")
def launch_browser(browser_type_launch_args, browser_type):
    return lambda **kw: browser_type.launch(**{**browser_type_launch_args, **kw})


@pytest.fixture(scope="package")
def browser(launch_browser):
    b = launch_browser()
    yield b
    b.close()


@pytest.fixture(scope="session")
def browser_type_launch_args(browser_type_launch_args):
    return {
        **browser_type_launch_args,
        "executable_path": str(CHROMIUM),
        "args": CHROMIUM_ARGS,
        "headless": True,
    }


@pytest.fixture(scope="package")
def browser_context_args():
    return {"viewport": {"width": 1440, "height": 900}}


@dataclass
class Guard:
    base_url: str
    external: list[str] = field(default_factory=list)
    console: list[str] = field(default_factory=list)
    allowed: list[str] = field(default_factory=list)  # console text a test expects

    def errors(self) -> list[str]:
        return [m for m in self.console if not any(a in m for a in self.allowed)]


_CSP_LISTENER = """
window.__csp = [];
document.addEventListener('securitypolicyviolation',
  (e) => window.__csp.push(`${e.violatedDirective} ${e.blockedURI}`));
"""

_AXE_RUN = """async (skip) => {
  const r = await axe.run(document, {resultTypes: ['violations']});
  return r.violations.filter(v => v.impact === 'serious' || v.impact === 'critical')
    .filter(v => !skip.includes(v.id))
    .map(v => `${v.id} (${v.impact}): ${v.help} at ${v.nodes.map(n => n.target).join(' | ')}`);
}"""


def guard_page(page, base_url: str) -> Guard:
    guard = Guard(base_url)

    def route(r):
        if r.request.url.startswith(base_url + "/") or r.request.url.startswith("data:"):
            r.continue_()
        else:
            guard.external.append(r.request.url)
            r.abort()

    page.route("**/*", route)
    page.on(
        "console",
        lambda m: guard.console.append(m.text) if m.type in ("error", "assert") else None,
    )
    page.on("pageerror", lambda e: guard.console.append(f"uncaught: {e}"))
    page.add_init_script(_CSP_LISTENER)
    return guard


def check_page(page, guard: Guard, *, axe_skip: tuple[str, ...] = ()) -> None:
    """The per-page checks: no foreign request, console error, CSP violation, or serious
    or critical axe-core violation (but the rules in ``axe_skip``)."""
    assert guard.external == [], f"requests left {guard.base_url}: {guard.external}"
    assert guard.errors() == [], f"console errors: {guard.errors()}"
    assert page.evaluate("window.__csp || []") == [], "CSP violations"
    # Runtime evaluation (DevTools protocol) is not subject to the page's CSP; a script tag
    # would be (and must be: the policy forbids inline scripts).
    page.evaluate(AXE.read_text() + "\n;0")
    violations = page.evaluate(_AXE_RUN, list(axe_skip))
    assert violations == [], "\n".join(violations)


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    report = yield
    if report.when == "call":
        item.call_failed = report.failed  # the page checks only judge a test that passed
    return report


@pytest.fixture
def ui(request, page, web):
    """A guarded page; ``ui.open(token, view)`` logs in through the form and waits for the
    view to be ready. The checks run when the test ends (if it passed so far)."""
    guard = guard_page(page, web.base_url)
    helper = UI(page, web, guard)
    yield helper
    if not getattr(request.node, "call_failed", True):
        check_page(page, guard)


class UI:
    def __init__(self, page, web: Web, guard: Guard) -> None:
        self.page, self.web, self.guard = page, web, guard

    def login(self, token: str, view: str = "map") -> None:
        p = self.page
        p.goto(f"{self.web.base_url}/ui/#/{view}")
        p.wait_for_selector('#app[data-ready="login"]')
        p.fill("#token", token)
        p.click("#login-form button[type=submit]")
        self.wait_ready(view)

    def wait_ready(self, view: str | None = None, floor: str | None = None) -> None:
        sel = '#app[data-ready="true"]'
        if view:
            sel += f'[data-view="{view}"]'
        if floor:
            sel += f'[data-floor="{floor}"]'
        try:
            self.page.wait_for_selector(sel, state="attached", timeout=15_000)
        except Exception as exc:
            got = self.page.eval_on_selector("#app", "a => JSON.stringify(a.dataset)")
            raise AssertionError(
                f"{sel} not reached: #app is {got}; who: {self.page.inner_text('#who')!r}; "
                f"console: {self.guard.console}"
            ) from exc

    def shot(self, name: str) -> None:
        """``make screenshots``: the page as a PNG in $OIL_SCREENSHOTS."""
        if SHOTS:
            Path(SHOTS).mkdir(parents=True, exist_ok=True)
            self.page.screenshot(path=str(Path(SHOTS) / f"{name}.png"))

    def floor(self) -> str:
        return self.page.get_attribute("#app", "data-floor")
