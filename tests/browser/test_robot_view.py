"""The viewer's robot view in headless Chromium against the running stack: for a robot plan it shows the replay
in step with the plan video (its pixels change when the time moves), one plotted series per commanded joint and
per end-effector command, the IK report and the calibration; a plan without a robot shows no robot view."""

import httpx
import pytest
from playwright.sync_api import Page

from cli.stack import Stack
from tests.browser import test_viewer
from tests.browser.test_viewer import PLAN_TIMEOUT_MS, open_plan
from tests.conftest import API_KEY
from tests.test_plans_e2e import submit

pytestmark = test_viewer.pytestmark  # skipped, or failed under LVP_REQUIRE_BROWSER, without Chromium
browser, page, client = test_viewer.browser, test_viewer.page, test_viewer.client  # the viewer tests' fixtures

SERIES = "id => Chart.getChart(document.getElementById(id)).data.datasets.filter(d => !d.limit).length"

# Seek the plan video to each time, wait for the replay to follow, and sample its pixels there.
REPLAY_PIXELS = """async (times) => {
  const video = document.getElementById('video'), replay = document.getElementById('replay');
  const samples = [];
  for (const t of times) {
    const followed = new Promise((resolve) => replay.addEventListener('seeked', resolve, { once: true }));
    video.currentTime = t;
    await followed;
    const canvas = document.createElement('canvas');
    canvas.width = replay.videoWidth;
    canvas.height = replay.videoHeight;
    const context = canvas.getContext('2d');
    context.drawImage(replay, 0, 0);
    samples.push({ time: replay.currentTime, pixels: Array.from(context.getImageData(0, 0, canvas.width,
                   canvas.height).data.filter((_, i) => i % 64 === 0)) });
  }
  return samples;
}"""


@pytest.mark.parametrize("robot, joints, end_effector", [("franka_panda", 7, 1), ("g1_inspire", 7, 6)])
def test_the_robot_view_plays_the_replay_and_plots_every_joint(
    page: Page, stack: Stack, client: httpx.Client, robot: str, joints: int, end_effector: int
) -> None:
    plan = submit(client, ["pick up the cup"], seed="4", robot=robot)
    open_plan(page, stack.url, plan["id"], API_KEY)
    page.wait_for_selector("body[data-done=true]", timeout=PLAN_TIMEOUT_MS)
    assert page.text_content("#status") == "succeeded", page.text_content("#problem")
    assert page.is_visible("#robot") and page.text_content("#robot-name") == robot
    assert page.get_attribute("#robot", "data-joints") == str(joints)
    assert page.evaluate(SERIES, "joint-positions") == joints == page.evaluate(SERIES, "joint-velocities")
    assert page.evaluate(SERIES, "end-effector") == end_effector
    commands = client.get(f"/v1/plans/{plan['id']}/commands").json()
    reached = sum(w["reached"] for w in commands["ik"]["waypoints"])
    assert page.get_attribute("#ik", "data-reached") == str(reached)
    assert "p_R = M p_C0 + t" in page.text_content("#calibration")
    page.wait_for_function("document.getElementById('replay').readyState >= 2")
    first, later = page.evaluate(REPLAY_PIXELS, [0.5, 2.5])
    assert first["time"] == pytest.approx(0.5, abs=0.05) and later["time"] == pytest.approx(2.5, abs=0.05)
    changed = sum(abs(a - b) > 24 for a, b in zip(first["pixels"], later["pixels"])) / len(first["pixels"])
    assert changed > 0.005  # the robot (and the hand) moved between the two times


def test_a_plan_without_a_robot_shows_no_robot_view(page: Page, stack: Stack, client: httpx.Client) -> None:
    plan = submit(client, ["pick up the cup"], seed="2", robot="none")
    open_plan(page, stack.url, plan["id"], API_KEY)
    page.wait_for_selector("body[data-done=true]", timeout=PLAN_TIMEOUT_MS)
    assert page.text_content("#status") == "succeeded"
    assert page.is_hidden("#robot") and page.get_attribute("#robot", "data-joints") is None
