"""A robot plan through the stack: the replay videos after the executor, then the MCAP and LeRobot exports over
HTTP and through `lvp export` (404 before the commands exist, 422 for an unknown format)."""

import io
import json
import subprocess
import sys
import tarfile
from pathlib import Path

import httpx
import pytest
from mcap.reader import make_reader

from cli.stack import Stack
from shared.video import probe
from tests.conftest import API_KEY
from tests.test_plans_e2e import submit, wait


@pytest.fixture
def client(stack: Stack) -> httpx.Client:
    return httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=60)


def test_robot_plan_has_its_replay_and_exports(client: httpx.Client, stack: Stack, tmp_path: Path) -> None:
    queued = submit(client, ["pick up the cup"], seed="3", robot="franka_panda")
    early = client.get(f"/v1/plans/{queued['id']}/export", params={"format": "mcap"})
    assert early.status_code == 404 and early.headers["content-type"].startswith("application/problem+json")
    plan = wait(client, queued["id"], timeout_s=240)
    assert plan["status"] == "succeeded", plan
    assert plan["backends"]["replay"] == "pyrender"
    video = probe(client.get(plan["links"]["video"]).content)
    for name, width in (("replay.mp4", video.width), ("replay_sbs.mp4", 2 * video.width)):
        info = probe(client.get(f"/v1/plans/{plan['id']}/artifacts/{name}").content)
        assert (info.frames, info.width, info.height, info.codec, info.fps) == (
            video.frames,
            width,
            video.height,
            "h264",
            video.fps,
        )
    commands = client.get(plan["links"]["commands"]).json()
    assert commands["collisions"]["colliding_points"] == 0

    bad = client.get(f"/v1/plans/{plan['id']}/export", params={"format": "bag"})
    assert bad.status_code == 422 and "format" in bad.text

    mcap = client.get(f"/v1/plans/{plan['id']}/export", params={"format": "mcap"})
    assert mcap.status_code == 200 and mcap.headers["content-type"] == "application/x-mcap"
    summary = make_reader(io.BytesIO(mcap.content)).get_summary()
    assert summary is not None
    topics = {c.topic for c in summary.channels.values()}
    assert {"/arm_controller/joint_trajectory", "/wrist_pose", "/camera/image/compressed", "/tf"} <= topics

    out = tmp_path / "plan.tar"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "cli.main",
            "export",
            plan["id"],
            "--format",
            "lerobot",
            "-o",
            str(out),
            "--url",
            stack.url,
            "--key",
            API_KEY,
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    with tarfile.open(out) as tar:
        info = json.load(tar.extractfile(f"{plan['id']}/meta/info.json"))  # type: ignore[arg-type]
    assert info["total_frames"] == video.frames and info["robot_type"] == "franka_panda"
