"""The plan viewer: one static page that follows a plan's status events and shows its video and wrist path.

The page carries no data and needs no key to load; it calls the API with the key its user types in."""

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import HTMLResponse, Response

from shared.errors import NotFound

VIEWER = Path(__file__).resolve().parents[1] / "viewer"
PAGE = (VIEWER / "index.html").read_text()
CSP = (
    "default-src 'none'; script-src 'self' 'unsafe-inline'; style-src 'unsafe-inline'; img-src blob:; "
    "media-src blob:; connect-src 'self'; form-action 'none'; frame-ancestors 'none'; base-uri 'none'"
)
"""The page's own inline script and style, its scripts under /viewer/assets, the API of its own origin, and the
blobs it downloads from it."""

ASSETS = {"chart.umd.min.js": VIEWER / "vendor" / "chart.umd.min.js", "robot.js": VIEWER / "robot.js"}
"""The page's scripts: the vendored chart library and the robot view, read once at start."""
SCRIPTS = {name: path.read_bytes() for name, path in ASSETS.items()}

router = APIRouter()


@router.get("/viewer", response_class=HTMLResponse, include_in_schema=False)
async def viewer() -> HTMLResponse:
    """The viewer page; `?plan=<id>` or `?extraction=<id>` fills in the id."""
    return HTMLResponse(PAGE, headers={"Content-Security-Policy": CSP})


@router.get("/viewer/assets/{name}", include_in_schema=False)
async def viewer_asset(name: str) -> Response:
    """A script of the viewer page, by name (only those in ASSETS)."""
    if name not in SCRIPTS:
        raise NotFound(f"no viewer asset {name!r}")
    return Response(
        SCRIPTS[name],
        media_type="text/javascript",
        headers={"Cache-Control": "public, max-age=3600", "X-Content-Type-Options": "nosniff"},
    )
