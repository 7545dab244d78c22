"""End to end through real HTTP, a real Redis and worker processes: submit, poll, download, extend, cancel."""

import hashlib
import time

import httpx
import numpy as np
import pytest

from cli.stack import Stack
from shared.video import decode_frames, probe
from tests.conftest import API_KEY
from tests.images import scene


@pytest.fixture
def client(stack: Stack) -> httpx.Client:
    return httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=30)


def submit(client: httpx.Client, instructions: list[str], **fields: str) -> dict:
    parts = [("image", ("scene.jpg", scene(), "image/jpeg"))] + [("instruction", (None, t)) for t in instructions]
    parts += [(k, (None, v)) for k, v in fields.items()]
    response = client.post("/v1/plans", files=parts)
    assert response.status_code == 202, response.text
    return response.json()


def wait(
    client: httpx.Client,
    plan_id: str,
    until: tuple[str, ...] = ("succeeded", "failed", "canceled"),
    timeout_s: float = 120,
    kind: str = "plans",
) -> dict:
    deadline = time.monotonic() + timeout_s
    while (plan := client.get(f"/v1/{kind}/{plan_id}").json())["status"] not in until:
        assert time.monotonic() < deadline, f"plan still {plan['status']}: {plan}"
        time.sleep(0.05)
    return plan


def test_one_stage_plan_to_downloadable_video(client: httpx.Client) -> None:
    plan = wait(client, submit(client, ["pick up the cup"], seed="3", robot="none")["id"])
    assert plan["status"] == "succeeded", plan
    assert plan["progress"] == 1 and plan["phase"] == "done"
    assert plan["backends"] == {"planner": "stub", "extractor": "mediapipe"}
    video = client.get(plan["links"]["video"])
    assert video.headers["content-type"] == "video/mp4"
    info = probe(video.content)
    assert (info.frames, info.width, info.height, info.codec, info.profile, info.pix_fmt) == (
        49,
        832,
        480,
        "h264",
        "High",
        "yuv420p",
    )
    assert video.content.index(b"moov") < video.content.index(b"mdat"), "not faststart"
    ranged = client.get(plan["links"]["video"], headers={"Range": "bytes=100-199"})
    assert ranged.status_code == 206 and ranged.content == video.content[100:200]
    manifest = client.get(plan["links"]["manifest.json"]).json()
    names = {a["name"] for a in manifest["artifacts"]}
    assert {
        "input.png",
        "video.mp4",
        "stages/1/video.mp4",
        "stages/1/stage.json",
        "stages/1/truth.json",
        "stages/1/depth.png",
    } <= names
    for entry in manifest["artifacts"]:
        data = client.get(f"/v1/plans/{plan['id']}/artifacts/{entry['name']}").content
        assert hashlib.sha256(data).hexdigest() == entry["sha256"] and len(data) == entry["size"]
    trajectory = client.get(plan["links"]["trajectory"]).json()
    assert trajectory["schema"] == "lvp.hand_trajectory/v1" and trajectory["frame_count"] == 49
    assert client.get(f"/v1/plans/{plan['id']}/commands").status_code == 404  # robot none: no executor step
    assert plan["timings"]["total_s"] > 0 and plan["stages"][0]["finished_at"]


def test_three_stage_plan_extends_from_history(client: httpx.Client) -> None:
    h = 5
    plan = submit(client, ["pick up the cup", "move it left", "put it down"], history_frames=str(h), robot="none")
    plan = wait(client, plan["id"])
    assert plan["status"] == "succeeded", plan
    frames = decode_frames(client.get(plan["links"]["video"]).content)
    assert len(frames) == 49 + 2 * (49 - h)
    stages = [
        decode_frames(client.get(f"/v1/plans/{plan['id']}/artifacts/stages/{k}/video.mp4").content) for k in (1, 2, 3)
    ]
    for before, after in zip(stages, stages[1:]):
        difference = np.abs(before[-h:].astype(int) - after[:h].astype(int)).mean()
        assert difference < 3, f"history frames differ by {difference:.1f} levels on average"
    for k in (1, 2):
        info = client.get(f"/v1/plans/{plan['id']}/artifacts/stages/{k + 1}/stage.json").json()
        assert info["history_frames"] == h and info["first_frame"] == 49 + (k - 1) * (49 - h)
    runs = plan["stages"]
    for earlier, later in zip(runs, runs[1:]):
        assert earlier["finished_at"] <= later["started_at"], "stages did not run in dependency order"


def test_cancel_running_and_queued_plans(client: httpx.Client) -> None:
    running = submit(client, [f"step {k}" for k in range(8)], robot="none")
    queued = submit(client, ["pick up the cup"], robot="none")
    wait(client, running["id"], until=("running",))
    for plan in (queued, running):
        asked = time.monotonic()
        assert client.post(f"/v1/plans/{plan['id']}/cancel").status_code == 202
        state = wait(client, plan["id"], until=("canceled",), timeout_s=5)
        while any(s["status"] == "running" for s in state["stages"]):
            assert time.monotonic() - asked < 5, f"a job still runs 5 s after cancel: {state['stages']}"
            state = client.get(f"/v1/plans/{plan['id']}").json()
            time.sleep(0.05)
    time.sleep(1.0)  # give a wrongly released job time to start
    for plan in (queued, running):
        stages = client.get(f"/v1/plans/{plan['id']}").json()["stages"]
        started = [s for s in stages if s["started_at"]]
        assert len(started) <= 1 and all(s["status"] in ("canceled", "succeeded") for s in started), stages
        assert all(s["status"] == "canceled" for s in stages if not s["started_at"])
    assert not any(s["started_at"] for s in client.get(f"/v1/plans/{queued['id']}").json()["stages"])
