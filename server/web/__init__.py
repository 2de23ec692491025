"""The web map: static files at ``/ui``, Swagger UI at ``/docs``, both served from this
package (Leaflet and swagger-ui-dist vendored under ``static/vendor``; nothing is fetched
from another origin), behind a Content-Security-Policy without ``unsafe-inline``.

``install_web(app)`` is called by :func:`server.main.create_app`; docs/ui.md describes the
views.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import HTMLResponse, RedirectResponse
from starlette.staticfiles import StaticFiles

from server.web.headers import SecurityHeadersMiddleware

STATIC = Path(__file__).parent / "static"

#: Swagger UI without inline script: the page loads the vendored bundle and
#: ``/ui/docs-init.js``, which reads the OpenAPI URL from the ``data-openapi`` attribute.
_DOCS_HTML = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title} — API docs</title>
<link rel="icon" type="image/png" href="/ui/vendor/swagger-ui/favicon-32x32.png">
<link rel="stylesheet" href="/ui/vendor/swagger-ui/swagger-ui.css">
<link rel="stylesheet" href="/ui/docs.css">
</head>
<body>
<main id="swagger-ui" data-openapi="{openapi_url}"></main>
<script src="/ui/vendor/swagger-ui/swagger-ui-bundle.js"></script>
<script src="/ui/docs-init.js"></script>
</body>
</html>
"""


def install_web(app: FastAPI) -> None:
    """Mount ``/ui`` and ``/docs`` on ``app`` and add the security headers.

    The app must be built with ``docs_url=None`` (FastAPI's own page loads Swagger UI from
    a CDN and initialises it with an inline script).
    """
    openapi_url = app.openapi_url or "/openapi.json"
    page = _DOCS_HTML.format(title=app.title, openapi_url=openapi_url)

    @app.get("/docs", include_in_schema=False)
    async def swagger_ui() -> HTMLResponse:
        return HTMLResponse(page)

    @app.get("/ui", include_in_schema=False)
    async def ui_root() -> RedirectResponse:
        return RedirectResponse("/ui/", status_code=307)

    app.mount("/ui", StaticFiles(directory=STATIC, html=True), name="ui")
    app.add_middleware(SecurityHeadersMiddleware)
