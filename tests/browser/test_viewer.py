"""The viewer page in headless Chromium against the running stack: it follows a plan's status events to the end,
plays its video and draws its wrist path from the trajectory, breaking the path where the hand was not seen (an
uploaded video with a stretch of frames without it); a bad key shows the API's problem detail.

Chromium is Debian's (`apt-get install chromium`); without it these tests skip, unless LVP_REQUIRE_BROWSER is set
(CI sets it, so there they fail instead)."""

import os
import shutil
from collections.abc import Iterator

import cv2
import httpx
import pytest
from playwright.sync_api import Browser, Page, sync_playwright

from cli.stack import Stack
from services.planner.backends.base import FPS
from shared.video import decode_frames, encode_mp4
from tests.conftest import API_KEY
from tests.extractor.stub_stages import make_stages, tabletop
from tests.test_plans_e2e import submit

CHROMIUM = shutil.which("chromium")
# Without these, Chromium keeps trying hosts this closed network refuses; as root it needs --no-sandbox.
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-sync",
    "--disable-background-networking",
    "--disable-component-update",
]
PLAN_TIMEOUT_MS = 180_000

if CHROMIUM is None and os.environ.get("LVP_REQUIRE_BROWSER"):
    pytest.fail("LVP_REQUIRE_BROWSER is set but no chromium is installed", pytrace=False)
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no chromium installed (apt-get install chromium)")


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        yield launched
        launched.close()


@pytest.fixture
def page(browser: Browser) -> Iterator[Page]:
    context = browser.new_context()
    opened = context.new_page()
    errors: list[str] = []
    opened.on("pageerror", lambda error: errors.append(str(error)))
    yield opened
    context.close()
    assert not errors, errors


@pytest.fixture
def client(stack: Stack) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=60) as opened:
        yield opened


def open_plan(page: Page, url: str, plan_id: str, key: str) -> None:
    page.goto(f"{url}/viewer?{'extraction' if plan_id.startswith('ex_') else 'plan'}={plan_id}")
    assert page.input_value("#id") == plan_id
    page.fill("#key", key)
    page.click("button[type=submit]")


def drawn_frames(trajectory: dict) -> int:
    """Frames with the hand's keypoints in the image: the points the viewer's wrist path goes through."""
    return sum(frame["keypoints_uv"] is not None for frame in trajectory["frames"])


def test_the_viewer_follows_a_plan_and_shows_its_video_and_wrist_path(
    page: Page, stack: Stack, client: httpx.Client
) -> None:
    plan = submit(client, ["pick up the cup"], seed="4", robot="franka_panda")
    open_plan(page, stack.url, plan["id"], API_KEY)
    page.wait_for_selector("body[data-done=true]", timeout=PLAN_TIMEOUT_MS)
    statuses = page.evaluate("window.lvpStatuses")
    assert statuses[-1] == "succeeded" and len(statuses) > 2, statuses  # it saw the plan change, not one poll
    assert page.text_content("#status") == "succeeded"
    assert page.eval_on_selector("#progress", "p => p.value") == 1
    page.wait_for_function("document.getElementById('video').readyState >= 1")
    assert page.eval_on_selector("#video", "v => v.duration") == pytest.approx(49 / 16, abs=0.1)
    trajectory = client.get(f"/v1/plans/{plan['id']}/trajectory").json()
    canvas = page.locator("#path")
    assert canvas.get_attribute("data-points") == str(drawn_frames(trajectory)) and drawn_frames(trajectory) > 40
    assert canvas.get_attribute("data-events") == str(len(trajectory["retargeting"]["gripper"]["events"]))
    assert page.eval_on_selector("#path", "c => [c.width, c.height]") == [832, 480]
    assert page.locator("#downloads a").all_text_contents() == ["trajectory.json", "commands.json"]


def test_a_video_with_frames_without_the_hand_is_drawn_with_a_gap(
    page: Page, stack: Stack, client: httpx.Client
) -> None:
    (stage,) = make_stages(6, with_release=False)
    frames = decode_frames(stage.video)
    frames[20:28] = cv2.resize(tabletop(), frames.shape[2:0:-1])  # the table alone: no hand to find
    video = encode_mp4(frames, FPS)
    # No robot: the gap is the trajectory's, and the reach across it is the executor's tests' business.
    extraction = client.post(
        "/v1/extractions", files=[("video", ("demo.mp4", video, "video/mp4"))], data={"robot": "none"}
    ).json()
    open_plan(page, stack.url, extraction["id"], API_KEY)
    page.wait_for_selector("body[data-done=true]", timeout=PLAN_TIMEOUT_MS)
    assert page.text_content("#status") == "succeeded", page.text_content("#problem")
    trajectory = client.get(f"/v1/extractions/{extraction['id']}/trajectory").json()
    assert drawn_frames(trajectory) <= 49 - 8
    assert page.locator("#path").get_attribute("data-points") == str(drawn_frames(trajectory))


def test_a_bad_key_shows_the_problem_detail(page: Page, stack: Stack, client: httpx.Client) -> None:
    plan = submit(client, ["pick up the cup"], robot="none")
    open_plan(page, stack.url, plan["id"], "not-a-key")
    page.wait_for_selector("body[data-done=true]")
    assert page.text_content("#problem").startswith("401 ")
    assert page.is_hidden("#plan") and page.is_hidden("#results")
