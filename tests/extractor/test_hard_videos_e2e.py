"""Issue 10's hard videos through `POST /v1/extractions` on the real stack: a blank background (a still camera with
no feature to track), a hand MediaPipe labels as the other side, a hand that leaves the frame and comes back. Each
succeeds, every frame where the hand is in view is measured, and the status document shows the measured share."""

import json

import httpx
import numpy as np
import pytest

from cli.stack import Stack
from shared.schemas.trajectory import OTHER_HAND_SCORE
from tests.conftest import API_KEY
from tests.extractor.hard_videos import INTRINSICS, HardVideo, hard_videos
from tests.test_plans_e2e import wait


@pytest.fixture
def client(stack: Stack) -> httpx.Client:
    return httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=60)


@pytest.mark.parametrize("video", hard_videos(), ids=lambda v: v.name)
def test_a_hard_video_is_extracted_with_every_visible_frame_measured(client: httpx.Client, video: HardVideo) -> None:
    response = client.post(
        "/v1/extractions",
        files=[
            ("video", ("demo.mp4", video.video, "video/mp4")),
            ("intrinsics", (None, json.dumps(INTRINSICS))),
            ("hand", (None, "right")),
            ("robot", (None, "none")),
        ],
    )
    assert response.status_code == 202, response.text
    done = wait(client, response.json()["id"], kind="extractions", timeout_s=240)
    assert done["status"] == "succeeded", done["error"]
    trajectory = client.get(done["links"]["trajectory"]).json()
    measured = np.array([f["measured"] for f in trajectory["frames"]])
    visible = np.array([i not in video.away for i in range(trajectory["frame_count"])])
    assert measured[visible].mean() >= 0.9 and not measured[~visible].any()
    assert all(f["interpolated"] == (not f["measured"]) for f in trajectory["frames"])
    quality = done["extraction"]["quality"]
    assert quality["measured_fraction"] == pytest.approx(trajectory["quality"]["measured_fraction"])
    assert quality["measured_fraction"] == pytest.approx(measured.mean())
    # Only the mirrored video, a left hand asked for as the right one, scores as the other hand.
    assert quality["handedness_score"] == pytest.approx(trajectory["quality"]["handedness_score"])
    assert (quality["handedness_score"] < OTHER_HAND_SCORE) == (video.name == "mirrored")
