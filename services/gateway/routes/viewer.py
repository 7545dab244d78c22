"""The plan viewer: one static page that follows a plan's status events and shows its video and wrist path.

The page carries no data and needs no key to load; it calls the API with the key its user types in."""

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import HTMLResponse

PAGE = (Path(__file__).resolve().parents[1] / "viewer" / "index.html").read_text()
CSP = ("default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; img-src blob:; media-src blob:; "
       "connect-src 'self'; form-action 'none'; frame-ancestors 'none'; base-uri 'none'")
"""The page's own inline script and style, the API of its own origin, and the blobs it downloads from it."""

router = APIRouter()


@router.get("/viewer", response_class=HTMLResponse, include_in_schema=False)
async def viewer() -> HTMLResponse:
    """The viewer page; `?plan=<id>` or `?extraction=<id>` fills in the id."""
    return HTMLResponse(PAGE, headers={"Content-Security-Policy": CSP})
