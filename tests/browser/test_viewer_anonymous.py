"""The viewer against a gateway that allows anonymous use: a `?plan=` link opens the plan at once, and with no
key typed in the page sends no Authorization header (an empty Bearer would be a wrong key, a 401)."""

from collections.abc import Iterator

import httpx
import pytest
from playwright.sync_api import Page, Request

from shared.settings import Settings
from tests.browser.test_viewer import browser, page, pytestmark  # noqa: F401  (fixtures and the skip)
from tests.conftest import Gateway
from tests.images import scene


@pytest.fixture
def anonymous(settings: Settings) -> Iterator[Gateway]:
    with Gateway(settings.model_copy(update={"api_keys": "", "allow_anonymous": True})) as gateway:
        yield gateway


def test_a_plan_link_opens_the_plan_without_a_key(page: Page, anonymous: Gateway) -> None:  # noqa: F811
    parts = [("image", ("a.jpg", scene(), "image/jpeg")), ("instruction", (None, "pick up the cup"))]
    plan = httpx.post(f"{anonymous.url}/v1/plans", files=parts, timeout=30).json()["id"]
    sent: list[Request] = []
    page.on("request", lambda request: sent.append(request) if "/v1/" in request.url else None)
    page.goto(f"{anonymous.url}/viewer?plan={plan}")  # nothing typed, nothing clicked
    page.wait_for_selector("#plan", state="visible", timeout=20_000)
    assert page.text_content("#status") == "queued" and page.is_hidden("#problem")
    assert sent and all("authorization" not in request.headers for request in sent)
