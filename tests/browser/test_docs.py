"""/docs: Swagger UI from the vendored bundle, started by an external script under the
page's CSP, reading this server's OpenAPI document."""

from __future__ import annotations

from tests.browser.conftest import check_page, guard_page


def test_swagger_ui_renders_the_api_without_cdn_or_csp_violation(page, web):
    guard = guard_page(page, web.base_url)
    page.goto(f"{web.base_url}/docs")
    page.wait_for_selector(".swagger-ui .info .title", timeout=15_000)
    assert "OIL" in page.inner_text(".swagger-ui .info .title")
    page.wait_for_selector('.opblock-summary-path[data-path="/v1/buildings"]')
    # Swagger UI nests the "copy path" and "expand" buttons inside its operation summary
    # button (its React markup, not ours); every other serious or critical rule holds.
    check_page(page, guard, axe_skip=("nested-interactive",))
