"""The viewer shows a best-of-N plan's candidates side by side with their scores, the chosen one marked (headless
Chromium against the session's stack; skipped without Chromium, as tests/browser/ are)."""

# ruff: noqa: F811  (pytest fixtures imported from tests.browser.test_viewer are named as parameters)

import httpx
from playwright.sync_api import Page

from cli.stack import Stack
from tests.browser.test_viewer import PLAN_TIMEOUT_MS, browser, client, open_plan, page, pytestmark  # noqa: F401
from tests.conftest import API_KEY
from tests.test_plans_e2e import submit


def test_the_viewer_shows_candidates_side_by_side_with_scores(
    page: Page,
    stack: Stack,
    client: httpx.Client,
) -> None:
    plan = submit(client, ["pick up the cup"], seed="8", robot="none", samples="2")
    open_plan(page, stack.url, plan["id"], API_KEY)
    page.wait_for_selector("body[data-done=true]", timeout=PLAN_TIMEOUT_MS)
    assert page.text_content("#status") == "succeeded", page.text_content("#problem")
    (stage,) = client.get(f"/v1/plans/{plan['id']}").json()["candidates"]
    figures = page.locator(".candidates[data-stage='1'] figure")
    assert figures.count() == 2 and page.is_visible("#candidates")
    assert page.locator(".candidates figure.chosen").get_attribute("data-candidate") == str(stage["chosen"])
    for candidate, caption in zip(stage["candidates"], figures.locator("figcaption").all_text_contents()):
        assert f"score {candidate['score']['score']:.3f}" in caption and "measured fraction" in caption
    page.wait_for_function("[...document.querySelectorAll('.candidates video')].every(v => v.readyState >= 1)")
    boxes = [figures.nth(i).bounding_box() for i in range(2)]
    assert boxes[0] and boxes[1] and boxes[0]["y"] == boxes[1]["y"] and boxes[0]["x"] < boxes[1]["x"]
