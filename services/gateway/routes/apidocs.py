"""The API's documentation pages, `/docs` (Swagger UI) and `/redoc` (ReDoc), with their scripts and styles served
by the gateway itself from the copies vendored in `services/gateway/apidocs/` (no CDN: they render offline)."""

from pathlib import Path

from fastapi import APIRouter
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse

from shared.errors import NotFound

ASSETS_DIR = Path(__file__).resolve().parents[1] / "apidocs"
ASSETS = {
    "swagger-ui-bundle.js": "text/javascript",
    "swagger-ui.css": "text/css",
    "redoc.standalone.js": "text/javascript",
    "favicon-32x32.png": "image/png",
}
"""What the pages load, by name, with its media type: only these files of the folder are served."""
ASSETS_ROUTE = "/docs/assets"
OPENAPI_URL = "/openapi.json"
TITLE = "Large Video Planner"
CSP = (
    "default-src 'none'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data:; font-src 'self' data:; connect-src 'self'; worker-src blob:; "
    "form-action 'none'; frame-ancestors 'none'; base-uri 'none'"
)
"""The pages' inline start-up scripts and the assets and API description of their own origin; nothing else (ReDoc
runs its search in a worker made from a blob)."""

router = APIRouter()


def _page(page: HTMLResponse) -> HTMLResponse:
    page.headers["Content-Security-Policy"] = CSP
    return page


@router.get("/docs", response_class=HTMLResponse, include_in_schema=False)
async def swagger_ui() -> HTMLResponse:
    return _page(
        get_swagger_ui_html(
            openapi_url=OPENAPI_URL,
            title=f"{TITLE} - Swagger UI",
            swagger_js_url=f"{ASSETS_ROUTE}/swagger-ui-bundle.js",
            swagger_css_url=f"{ASSETS_ROUTE}/swagger-ui.css",
            swagger_favicon_url=f"{ASSETS_ROUTE}/favicon-32x32.png",
            # No badge that sends the API description to swagger.io's online validator.
            swagger_ui_parameters={"validatorUrl": None},
        )
    )


@router.get("/redoc", response_class=HTMLResponse, include_in_schema=False)
async def redoc() -> HTMLResponse:
    return _page(
        get_redoc_html(
            openapi_url=OPENAPI_URL,
            title=f"{TITLE} - ReDoc",
            redoc_js_url=f"{ASSETS_ROUTE}/redoc.standalone.js",
            redoc_favicon_url=f"{ASSETS_ROUTE}/favicon-32x32.png",
            with_google_fonts=False,
        )
    )


@router.get(f"{ASSETS_ROUTE}/{{name}}", include_in_schema=False)
async def asset(name: str) -> FileResponse:
    """One vendored file of the documentation pages, by name (only those in ASSETS)."""
    if name not in ASSETS:
        raise NotFound(f"no documentation asset {name!r}")
    return FileResponse(
        ASSETS_DIR / name,
        media_type=ASSETS[name],
        headers={"Cache-Control": "public, max-age=86400", "X-Content-Type-Options": "nosniff"},
    )
