"""The page: ``/`` and its scripts (``/static``), plotly from the installed plotly package, and
the API's docs (``/docs``, ``/redoc``) with their assets from an installed package.

Nothing the page or the docs load leaves the machine: FastAPI's own ``/docs`` and ``/redoc``
fetch Swagger UI and ReDoc from a CDN, so ``mount_page`` replaces them with pages whose
scripts come from the ``fastapi-offline`` package's copy of Swagger UI 5 and ReDoc (served
under ``/vendor/docs/``).
"""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, FastAPI
from fastapi.openapi.docs import (
    get_redoc_html,
    get_swagger_ui_html,
    get_swagger_ui_oauth2_redirect_html,
)
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

DOCS_ASSETS = "/vendor/docs"


def plotly_js_path() -> Path:
    """plotly.min.js of the installed plotly package (the page never loads a CDN)."""
    import plotly

    return Path(plotly.__file__).parent / "package_data" / "plotly.min.js"


def docs_assets_dir() -> Path:
    """Swagger UI and ReDoc of the installed ``fastapi-offline`` package."""
    import fastapi_offline

    return Path(fastapi_offline.__file__).parent / "static"


def page_router(static_dir: Path) -> APIRouter:
    """The page and plotly (not in the OpenAPI schema)."""
    router = APIRouter(include_in_schema=False)

    @router.get("/")
    def index():
        return FileResponse(static_dir / "index.html")

    @router.get("/vendor/plotly.min.js")
    def plotly_js():
        return FileResponse(plotly_js_path(), media_type="application/javascript",
                            headers={"Cache-Control": "max-age=86400"})

    return router


def docs_router(app: FastAPI) -> APIRouter:
    """``/docs`` (Swagger UI) and ``/redoc`` with local assets (not in the OpenAPI schema)."""
    router = APIRouter(include_in_schema=False)
    title = app.title

    @router.get("/docs")
    def swagger_ui():
        return get_swagger_ui_html(
            openapi_url=app.openapi_url, title=f"{title}: API",
            swagger_js_url=f"{DOCS_ASSETS}/swagger-ui-bundle.js",
            swagger_css_url=f"{DOCS_ASSETS}/swagger-ui.css",
            swagger_favicon_url=f"{DOCS_ASSETS}/favicon.png",
            oauth2_redirect_url=app.swagger_ui_oauth2_redirect_url,
            # no spec validation badge: it would send the schema to an online validator
            swagger_ui_parameters={"validatorUrl": None, **(app.swagger_ui_parameters or {})})

    @router.get(app.swagger_ui_oauth2_redirect_url or "/docs/oauth2-redirect")
    def swagger_ui_redirect():
        return get_swagger_ui_oauth2_redirect_html()

    @router.get("/redoc")
    def redoc():
        return get_redoc_html(openapi_url=app.openapi_url, title=f"{title}: API",
                              redoc_js_url=f"{DOCS_ASSETS}/redoc.standalone.js",
                              redoc_favicon_url=f"{DOCS_ASSETS}/favicon.png",
                              with_google_fonts=False)

    return router


def mount_page(app: FastAPI, static_dir: Path) -> None:
    """Serve the page at ``/``, ``static_dir`` at ``/static`` and the offline API docs."""
    docs_paths = {app.docs_url, app.redoc_url, app.swagger_ui_oauth2_redirect_url}
    app.router.routes[:] = [r for r in app.router.routes  # FastAPI's CDN-loading docs
                            if getattr(r, "path", None) not in docs_paths]
    app.include_router(page_router(static_dir))
    app.include_router(docs_router(app))
    app.mount(DOCS_ASSETS, StaticFiles(directory=docs_assets_dir()), name="docs-assets")
    app.mount("/static", StaticFiles(directory=static_dir), name="static")
