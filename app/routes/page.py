"""The page: ``/`` and its scripts (``/static``), and plotly from the installed package."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, FastAPI
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles


def plotly_js_path() -> Path:
    """plotly.min.js of the installed plotly package (the page never loads a CDN)."""
    import plotly

    return Path(plotly.__file__).parent / "package_data" / "plotly.min.js"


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


def mount_page(app: FastAPI, static_dir: Path) -> None:
    """Serve the page at ``/`` and ``static_dir`` at ``/static``."""
    app.include_router(page_router(static_dir))
    app.mount("/static", StaticFiles(directory=static_dir), name="static")
