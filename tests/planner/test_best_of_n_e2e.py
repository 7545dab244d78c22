"""Best-of-N end to end with the stub planner: a 2-stage `samples=3` plan through the session's stack (gateway and
one worker per queue as processes, real Redis, real HTTP). Each stage's three candidates are extracted and executed
as their own jobs, scored, and the best continues the plan; bad `samples` values are refused with 422."""

import hashlib

import httpx
import numpy as np
import pytest

from cli.stack import Stack
from shared.video import decode_frames
from tests.conftest import API_KEY
from tests.images import scene
from tests.test_plans_e2e import submit, wait

SAMPLES, HISTORY = 3, 5
COMPONENTS = ("measured_fraction", "camera_stillness", "ik_reached_fraction", "joint_limit_margin", "smoothness")


@pytest.fixture
def client(stack: Stack) -> httpx.Client:
    return httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=30)


def test_two_stage_best_of_three_plan(client: httpx.Client) -> None:
    submitted = submit(
        client,
        ["pick up the cup", "put it down"],
        samples=str(SAMPLES),
        seed="5",
        history_frames=str(HISTORY),
        robot="franka_panda",
    )
    assert submitted["options"]["samples"] == SAMPLES
    plan = wait(client, submitted["id"], timeout_s=400)
    assert plan["status"] == "succeeded", plan["error"]
    root = f"/v1/plans/{plan['id']}"
    assert [stage["stage"] for stage in plan["candidates"]] == [1, 2]
    chosen_videos = []
    for stage in plan["candidates"]:
        k = stage["stage"]
        assert [c["candidate"] for c in stage["candidates"]] == [1, 2, 3]
        assert all(c["status"] == "succeeded" for c in stage["candidates"])
        scores = [c["score"] for c in stage["candidates"]]
        best = max(scores, key=lambda s: (s["score"], -s["candidate"]))
        assert stage["chosen"] == best["candidate"] and [s["chosen"] for s in scores].count(True) == 1
        for score in scores:
            assert set(COMPONENTS) <= score.keys() and all(score[c] is not None for c in COMPONENTS)
            weights = score["weights"]
            expected = sum(weights[c] * score[c] for c in COMPONENTS) / sum(weights[c] for c in COMPONENTS)
            assert score["score"] == pytest.approx(expected, abs=1e-6)
        assert len({s["seed"] for s in scores}) == SAMPLES
        for candidate in stage["candidates"]:
            links = candidate["links"]
            assert set(links) == {"video", "trajectory", "commands", "score"}
            assert client.get(links["score"]).json() == candidate["score"]
            assert client.get(links["trajectory"]).json()["frame_count"] == 49
            assert client.get(links["commands"]).json()["robot"] == "franka_panda"
        videos = [client.get(c["links"]["video"]).content for c in stage["candidates"]]
        assert len({hashlib.sha256(v).hexdigest() for v in videos}) == SAMPLES  # distinct motions
        stage_video = client.get(f"{root}/artifacts/stages/{k}/video.mp4").content
        assert stage_video == videos[stage["chosen"] - 1]
        info = client.get(f"{root}/artifacts/stages/{k}/stage.json").json()
        assert info["candidate"] == stage["chosen"] and [s["score"] for s in info["candidates"]] == [
            s["score"] for s in scores
        ]
        chosen_videos.append(decode_frames(stage_video))
    plan_video = decode_frames(client.get(plan["links"]["video"]).content)
    expected = np.concatenate([chosen_videos[0], chosen_videos[1][HISTORY:]])
    assert plan_video.shape == expected.shape
    assert np.abs(plan_video.astype(int) - expected.astype(int)).mean() < 2  # the same frames, encoded once more
    trajectory = client.get(plan["links"]["trajectory"]).json()
    assert trajectory["frame_count"] == 49 + 49 - HISTORY
    assert client.get(plan["links"]["commands"]).json()["robot"] == "franka_panda"


@pytest.mark.parametrize("value", ["0", "9", "x"])
def test_bad_samples_are_refused(client: httpx.Client, value: str) -> None:
    before = client.get("/v1/plans").json()["items"]
    form = client.post(
        "/v1/plans",
        files=[
            ("image", ("scene.jpg", scene(), "image/jpeg")),
            ("instruction", (None, "pick up the cup")),
            ("samples", (None, value)),
        ],
    )
    assert form.status_code == 422 and form.headers["content-type"] == "application/problem+json"
    assert "samples" in form.text
    body = {
        "image": "data:image/png;base64,iVBORw0KGgo=",
        "instruction": "pick up the cup",
        "samples": int(value) if value.isdigit() else value,
    }
    as_json = client.post("/v1/plans", json=body)
    assert as_json.status_code == 422 and "samples" in as_json.text
    assert client.get("/v1/plans").json()["items"] == before
