"""Extractions of user videos, plans executed on a robot, depth uploads and re-planned executions, end to end."""

import io
import json

import cv2
import httpx
import numpy as np
import pytest
from PIL import Image
from redis import Redis

from cli.stack import Stack
from services.planner.backends.base import StageInput
from services.planner.backends.stub.backend import StubBackend
from shared.geometry import default_intrinsics
from shared.schemas.common import Intrinsics
from shared.settings import Settings
from shared.video import encode_mp4
from tests.conftest import API_KEY
from tests.extractor.stub_stages import make_stages
from tests.gateway.test_plan_validation import assert_nothing_happened
from tests.images import huge_png_header, scene
from tests.test_plans_e2e import submit, wait

K = default_intrinsics(832, 480)


@pytest.fixture(scope="module")
def demo_video() -> bytes:
    """A 49-frame stub stage, standing in for a human demonstration filmed by hand."""
    image = np.asarray(Image.open(io.BytesIO(scene(832, 480))).convert("RGB"))
    out = StubBackend().generate(
        StageInput(
            stage=1,
            num_stages=1,
            instruction="pick",
            image=image,
            history=None,
            seed=5,
            steps=1,
            text_guidance=0,
            history_guidance=0,
            intrinsics=Intrinsics(**K),
        ),
        lambda f: None,
    )
    return encode_mp4(out.frames, 16)


@pytest.fixture
def client(stack: Stack) -> httpx.Client:
    return httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=60)


def test_extraction_of_a_user_video(client: httpx.Client, demo_video: bytes) -> None:
    response = client.post(
        "/v1/extractions",
        files=[
            ("video", ("demo.mp4", demo_video, "video/mp4")),
            ("intrinsics", (None, json.dumps(K))),
            ("robot", (None, "g1_inspire")),
        ],
    )
    assert response.status_code == 202, response.text
    extraction_id = response.json()["id"]
    assert response.headers["location"] == f"/v1/extractions/{extraction_id}"
    done = wait(client, extraction_id, kind="extractions")
    assert done["status"] == "succeeded" and done["kind"] == "extraction", done["error"]
    trajectory = client.get(done["links"]["trajectory"]).json()
    assert trajectory["intrinsics_source"] == "request" and trajectory["frame_count"] == 49
    assert client.get(done["links"]["commands"]).json()["robot"] == "g1_inspire"
    assert client.get(f"/v1/plans/{extraction_id}").status_code == 404  # an extraction is not a plan


def test_a_depth_map_in_centimetres_is_not_used_and_the_status_says_why(client: httpx.Client) -> None:
    stage = make_stages(0, with_release=False)[0]
    millimetres = cv2.imdecode(np.frombuffer(stage.depth_png, np.uint8), cv2.IMREAD_UNCHANGED)
    centimetres = cv2.imencode(".png", (millimetres // 10).astype(np.uint16))[1].tobytes()
    k = stage.truth.intrinsics
    response = client.post(
        "/v1/extractions",
        files=[
            ("video", ("stage.mp4", stage.video, "video/mp4")),
            ("depth", ("depth.png", centimetres, "image/png")),
            ("intrinsics", (None, json.dumps({"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy}))),
            ("robot", (None, "none")),
        ],
    )
    assert response.status_code == 202, response.text
    done = wait(client, response.json()["id"], kind="extractions")
    assert done["status"] == "succeeded", done["error"]
    assert "is it in millimetres" in done["extraction"]["quality"]["depth_unused"]
    assert client.get(done["links"]["trajectory"]).json()["depth_used"] is False


def test_a_video_without_a_hand_fails_with_a_problem_detail(client: httpx.Client) -> None:
    empty = encode_mp4(np.full((16, 480, 832, 3), 128, dtype=np.uint8), 16)
    response = client.post("/v1/extractions", files=[("video", ("empty.mp4", empty, "video/mp4"))])
    assert response.status_code == 202, response.text
    done = wait(client, response.json()["id"], kind="extractions")
    assert done["status"] == "failed" and done["extraction"]["status"] == "failed"
    error = done["error"]
    assert error["type"] == "/problems/stage-failed" and "no right hand was found" in error["detail"], error
    assert error["instance"] == f"/v1/extractions/{done['id']}"
    assert "Traceback" not in json.dumps(done)
    assert client.get(f"/v1/extractions/{done['id']}/trajectory").status_code == 404


def test_plan_on_a_robot_then_replanned_execution(client: httpx.Client) -> None:
    plan = wait(client, submit(client, ["pick up the cup"], robot="g1_inspire", seed="2")["id"])
    assert plan["status"] == "succeeded", plan
    assert plan["execution"]["status"] == "succeeded" and plan["backends"]["executor"] == "pinocchio"
    commands = client.get(plan["links"]["commands"]).json()
    assert commands["robot"] == "g1_inspire" and commands["control_hz"] == 5
    replanned = client.post(f"/v1/plans/{plan['id']}/executions", json={"robot": "franka_panda"})
    assert replanned.status_code == 200, replanned.text
    assert replanned.json()["robot"] == "franka_panda"
    location = replanned.headers["location"]
    assert location.endswith("/artifacts/executions/1/commands.json")
    assert client.get(location).json() == replanned.json()
    assert "executions/1/commands.json" in client.get(f"/v1/plans/{plan['id']}").json()["links"]


def test_depth_upload_is_mapped_onto_the_planner_frame(client: httpx.Client) -> None:
    depth = np.full((480, 640), 650, np.uint16)
    out = io.BytesIO()
    Image.fromarray(depth).save(out, format="PNG")
    parts = [
        ("image", ("scene.jpg", scene(640, 480), "image/jpeg")),
        ("instruction", (None, "pick it up")),
        ("depth", ("depth.png", out.getvalue(), "image/png")),
        ("robot", (None, "none")),
    ]
    plan = client.post("/v1/plans", files=parts).json()
    stored = Image.open(io.BytesIO(client.get(f"/v1/plans/{plan['id']}/artifacts/depth.png").content))
    assert stored.size == (832, 480) and np.asarray(stored).min() == 650 == np.asarray(stored).max()


BAD_VIDEOS = {
    "no video": [("robot", (None, "none"))],
    "video field holding text": [("video", (None, "hello"))],
    "text file": [("video", ("a.mp4", b"this is not a video at all", "video/mp4"))],
    "empty file": [("video", ("a.mp4", b"", "video/mp4"))],
    "truncated mp4": [("video", ("a.mp4", b"\x00\x00\x00\x20ftypisom" + b"\x00" * 64, "video/mp4"))],
}


@pytest.mark.parametrize("case", list(BAD_VIDEOS))
def test_bad_extraction_uploads_are_4xx(api: httpx.Client, redis: Redis, settings: Settings, case: str) -> None:
    response = api.post("/v1/extractions", files=BAD_VIDEOS[case])
    assert 400 <= response.status_code < 500, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    assert_nothing_happened(redis, settings)


def test_depth_of_the_wrong_size_is_refused_from_its_header(
    api: httpx.Client, redis: Redis, settings: Settings
) -> None:
    """An 8000x8000 map (64 megapixels, 256 MB decoded) for a 640x480 video: its size is refused before its pixels
    are decompressed (this one's would not fill a row)."""
    video = encode_mp4(np.full((3, 480, 640, 3), 128, np.uint8), 16.0)
    depth = huge_png_header(8000, 8000, bit_depth=16)
    parts = [("video", ("a.mp4", video, "video/mp4")), ("depth", ("d.png", depth, "image/png"))]
    response = api.post("/v1/extractions", files=parts)
    assert response.status_code == 422, response.text
    assert response.json()["detail"] == "depth is 8000x8000 but must match its image, 640x480"
    assert_nothing_happened(redis, settings)


def test_depth_of_the_wrong_size_is_422(api: httpx.Client, redis: Redis, settings: Settings) -> None:
    out = io.BytesIO()
    Image.fromarray(np.zeros((10, 10), np.uint16)).save(out, format="PNG")
    parts = [
        ("image", ("scene.jpg", scene(640, 480), "image/jpeg")),
        ("instruction", (None, "x")),
        ("depth", ("depth.png", out.getvalue(), "image/png")),
    ]
    response = api.post("/v1/plans", files=parts)
    assert response.status_code == 422 and "must match its image" in response.json()["detail"]
    assert_nothing_happened(redis, settings)
