"""Bad input that used to get through (a 202 for a plan bound to fail, or a 500): each is a 4xx problem detail now,
with nothing stored or enqueued, and an Idempotency-Key used on it is free again at once."""

import base64
import json
import time

import httpx
import numpy as np
import pytest
from redis import Redis

from shared.settings import Settings
from shared.video import encode_mp4
from tests.gateway.test_plan_validation import TEXT, assert_nothing_happened, image, post
from tests.images import scene

TINY = scene(64, 48)
OVERFLOWING = json.dumps({"fx": 1e308, "fy": 1e308, "cx": -1e308, "cy": 24})
DEEP = "[" * 10_000 + "]" * 10_000
NOT_A_ROTATION = json.dumps({"rotation": [[2, 0, 0], [0, 2, 0], [0, 0, 2]], "translation": [0, 0, 0]})
REFLECTION = json.dumps({"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]})
MILLIMETRES = json.dumps({"fx": 4.2, "fy": 4.2, "cx": 320, "cy": 240})
"""A phone's focal length in millimetres where pixels belong: a 178 degree field of view on the 640x480 scene."""
FAR_PRINCIPAL_POINT = json.dumps({"fx": 500, "fy": 500, "cx": -5000, "cy": 240})
PORTRAIT = scene(480, 640)
ABOVE_THE_CROP = json.dumps({"fx": 500, "fy": 500, "cx": 240, "cy": -600})
"""Within one image size of the 480x640 portrait image, but the planner frame is its middle 832x480 band: there the
principal point lies 1355 px above a frame 480 px high, which the extractor refuses after the plan has run."""

MULTIPART = {
    "intrinsics that overflow on the planner frame": lambda: (image(TINY), TEXT + [("intrinsics", OVERFLOWING)]),
    "10000-deep calibration": lambda: (image(), TEXT + [("calibration", DEEP)]),
    "1x1 image": lambda: (image(scene(1, 1, "PNG"), "dot.png"), TEXT),
    "whitespace-only instruction": lambda: (image(), [("instruction", " \t ")]),
    "NUL in the instruction": lambda: (image(), [("instruction", "pick up\x00 the cup")]),
    "bell in the instruction": lambda: (image(), [("instruction", "pick up the cup\x07")]),
    "calibration that scales": lambda: (image(), TEXT + [("calibration", NOT_A_ROTATION)]),
    "calibration that reflects": lambda: (image(), TEXT + [("calibration", REFLECTION)]),
    "intrinsics in millimetres": lambda: (image(), TEXT + [("intrinsics", MILLIMETRES)]),
    "principal point far outside the image": lambda: (image(), TEXT + [("intrinsics", FAR_PRINCIPAL_POINT)]),
    "principal point far outside the planner frame's crop": lambda: (
        image(PORTRAIT),
        TEXT + [("intrinsics", ABOVE_THE_CROP)],
    ),
}


def test_a_plan_with_intrinsics_in_millimetres_is_refused_before_its_depth_map_is_read(
    api: httpx.Client, redis: Redis, settings: Settings
) -> None:
    files, data = MULTIPART["intrinsics in millimetres"]()
    response = post(api, files=files + [("depth", ("d.png", b"not a png", "image/png"))], data=data)
    assert response.status_code == 422, response.text
    assert response.json()["errors"][0]["field"] == "intrinsics"
    assert_nothing_happened(redis, settings)


def test_intrinsics_the_planner_frames_crop_breaks_are_named_for_it(api: httpx.Client) -> None:
    files, data = MULTIPART["principal point far outside the planner frame's crop"]()
    error = post(api, files=files, data=data).json()["errors"][0]
    assert error["field"] == "intrinsics"
    assert error["message"].startswith("cropped and scaled onto the 832x480 planner frame, the principal point")


@pytest.mark.parametrize("case", list(MULTIPART))
def test_bad_multipart_plan_is_422(api: httpx.Client, redis: Redis, settings: Settings, case: str) -> None:
    files, data = MULTIPART[case]()
    response = post(api, files=files, data=data)
    assert response.status_code == 422, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    assert_nothing_happened(redis, settings)


def data_uri(content: bytes = TINY) -> str:
    return "data:image/jpeg;base64," + base64.b64encode(content).decode()


JSON_BODIES = {
    "steps true": {"steps": True},
    "seed false": {"seed": False},
    "text_guidance true": {"text_guidance": True},
    "history_frames true": {"history_frames": True},
    "intrinsics with a boolean": {"intrinsics": {"fx": True, "fy": 500, "cx": 32, "cy": 24}},
    "calibration with booleans": {"calibration": {"rotation": [[True, 0, 0], [0, True, 0], [0, 0, True]]}},
    "calibration that scales": {"calibration": json.loads(NOT_A_ROTATION)},
    "blank instruction": {"instruction": "   "},
}


@pytest.mark.parametrize("case", list(JSON_BODIES))
def test_bad_json_plan_is_422(api: httpx.Client, redis: Redis, settings: Settings, case: str) -> None:
    body = {"image": data_uri(), "instruction": "pick up the cup", **JSON_BODIES[case]}
    response = api.post("/v1/plans", json=body)
    assert response.status_code == 422, response.text
    assert_nothing_happened(redis, settings)


def test_deeply_nested_json_body_is_400(api: httpx.Client, redis: Redis, settings: Settings) -> None:
    text = '{"image": "x", "instruction": "a", "calibration": ' + DEEP + "}"
    response = api.post("/v1/plans", content=text, headers={"Content-Type": "application/json"})
    assert response.status_code == 400, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    assert_nothing_happened(redis, settings)


def test_extraction_with_a_calibration_that_is_no_rotation_is_422(
    api: httpx.Client, redis: Redis, settings: Settings
) -> None:
    parts = [
        ("video", ("a.mp4", b"\0\0\0\x18ftypisom" + b"\0" * 64, "video/mp4")),
        ("calibration", (None, NOT_A_ROTATION)),
    ]
    response = api.post("/v1/extractions", files=parts)
    assert response.status_code == 422, response.text
    assert response.json()["errors"][0]["field"] == "calibration.rotation"
    assert_nothing_happened(redis, settings)


def test_extraction_with_intrinsics_in_millimetres_is_422(api: httpx.Client, redis: Redis, settings: Settings) -> None:
    """The intrinsics are checked before the depth map is decoded: this one is not a PNG, and is never read."""
    video = encode_mp4(np.full((3, 480, 640, 3), 128, np.uint8), 16.0)
    parts = [
        ("video", ("a.mp4", video, "video/mp4")),
        ("intrinsics", (None, MILLIMETRES)),
        ("depth", ("d.png", b"not a png", "image/png")),
    ]
    response = api.post("/v1/extractions", files=parts)
    assert response.status_code == 422, response.text
    error = response.json()["errors"][0]
    assert error["field"] == "intrinsics" and "178 degree field of view" in error["message"]
    assert_nothing_happened(redis, settings)


def test_an_extraction_of_a_video_too_long_to_decode_at_once_is_413(
    api: httpx.Client, redis: Redis, settings: Settings
) -> None:
    """2000 frames of 3840x160 (within the frame and side limits) take 3.7 GB decoded; reduced to the extractor's
    frame budget they would be 122 pixels high, too few to find a hand in: refused before anything is stored."""
    band = np.full((160, 3840, 3), 128, np.uint8)
    video = encode_mp4(np.broadcast_to(band, (2000, *band.shape)), 16.0)
    response = api.post("/v1/extractions", files=[("video", ("long.mp4", video, "video/mp4"))])
    assert response.status_code == 413, response.text
    assert "at most 1165 frames at this size" in response.json()["detail"]
    assert_nothing_happened(redis, settings)


def test_a_refused_request_frees_its_idempotency_key_at_once(
    api: httpx.Client, redis: Redis, settings: Settings
) -> None:
    files, data = MULTIPART["intrinsics that overflow on the planner frame"]()
    parts = files + [(key, (None, value)) for key, value in data]
    for _ in range(2):
        started = time.monotonic()
        response = api.post("/v1/plans", files=parts, headers={"Idempotency-Key": "overflow-1"})
        assert response.status_code == 422, response.text
        assert time.monotonic() - started < 2
    assert not redis.keys("lvp:idem:*")
    assert_nothing_happened(redis, settings)
