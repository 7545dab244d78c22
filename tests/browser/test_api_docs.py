"""`/docs` (Swagger UI) and `/redoc` (ReDoc) in headless Chromium with every request off this gateway refused:
both pages render the API's operations from the assets the gateway serves itself, and ask for nothing else."""

from urllib.parse import urlsplit

import pytest
from playwright.sync_api import Page, Route

from tests.browser.test_viewer import browser, page, pytestmark  # noqa: F401  (fixtures and the skip)
from tests.conftest import Gateway

OPERATIONS = ("/v1/plans", "/v1/plans/{id}/events", "/v1/extractions", "/v1/executions")
REDOC_LOGO = "https://cdn.redoc.ly/redoc/logo-mini.svg"
"""ReDoc 2 always shows its attribution logo from its CDN; the page's CSP blocks it (the browser reports that on the
console) and ReDoc then leaves the logo out."""


def offline(opened: Page, gateway: Gateway) -> list[str]:
    """Abort every request to another host than the gateway's; the list of those that were tried."""
    refused: list[str] = []

    def route(request_route: Route) -> None:
        url = request_route.request.url
        if urlsplit(url).netloc == urlsplit(gateway.url).netloc or url.startswith(("data:", "blob:")):
            request_route.continue_()
        else:
            refused.append(url)
            request_route.abort()

    opened.route("**/*", route)
    return refused


@pytest.mark.parametrize(
    ("path", "operation_selector"), [("/docs", ".opblock"), ("/redoc", "[data-section-id^='operation/']")]
)
def test_api_docs_render_offline(page: Page, gateway: Gateway, path: str, operation_selector: str) -> None:  # noqa: F811
    refused = offline(page, gateway)
    console: list[str] = []
    page.on("console", lambda message: console.append(message.text) if message.type == "error" else None)
    page.goto(f"{gateway.url}{path}")
    page.wait_for_selector(operation_selector, timeout=30_000)
    text = page.inner_text("body")
    for operation in OPERATIONS:
        assert operation in text, f"{path} does not show {operation}"
    assert refused == [], refused  # the CSP stopped it in the page, or nothing tried
    assert [line for line in console if REDOC_LOGO not in line] == [], console
