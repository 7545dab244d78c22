"""Every malformed POST /v1/plans gets a 4xx problem detail, and nothing is enqueued or written."""

import base64
import json
from pathlib import Path

import httpx
import pytest
from redis import Redis

from shared.queue import QUEUES
from shared.settings import Settings
from tests.images import huge_png_header, scene

JPEG = scene()


def post(api: httpx.Client, files: list | None, data: list) -> httpx.Response:
    """A multipart POST; text fields go in as parts without a filename, as browsers send them."""
    parts = (files or []) + [(key, (None, value)) for key, value in data]
    return api.post("/v1/plans", files=parts)


def image(content: bytes = JPEG, name: str = "scene.jpg") -> list:
    return [("image", (name, content, "image/jpeg"))]


TEXT = [("instruction", "pick up the cup")]

BAD_REQUESTS = {
    "no image": lambda: (None, TEXT),
    "image field holding text": lambda: ([("image", (None, "not a file"))], TEXT),
    "truncated JPEG": lambda: (image(JPEG[: len(JPEG) // 2]), TEXT),
    "0-byte file": lambda: (image(b""), TEXT),
    "25 MB file": lambda: (image(b"\xff\xd8" + b"\0" * (25 * 2**20)), TEXT),
    "30000x30000 PNG": lambda: (image(huge_png_header(30000, 30000), "huge.png"), TEXT),
    "text file as image": lambda: (image(b"hello, I am not an image", "notes.txt"), TEXT),
    "GIF": lambda: (image(b"GIF89a\x01\x00\x01\x00\x00\x00\x00;", "a.gif"), TEXT),
    "no instruction": lambda: (image(), []),
    "empty instruction": lambda: (image(), [("instruction", "")]),
    "1001-character instruction": lambda: (image(), [("instruction", "x" * 1001)]),
    "9 stages": lambda: (image(), [("instruction", f"step {i}") for i in range(9)]),
    "unknown robot": lambda: (image(), TEXT + [("robot", "r2d2")]),
    "malformed intrinsics JSON": lambda: (image(), TEXT + [("intrinsics", '{"fx": 500, "fy": ')]),
    "intrinsics missing a field": lambda: (image(), TEXT + [("intrinsics", '{"fx": 500, "fy": 500, "cx": 1}')]),
    "negative focal length": lambda: (image(), TEXT + [("intrinsics", '{"fx": -5, "fy": 500, "cx": 1, "cy": 2}')]),
    "NaN in a number": lambda: (image(), TEXT + [("text_guidance", "NaN")]),
    "NaN inside intrinsics": lambda: (image(), TEXT + [("intrinsics", '{"fx": NaN, "fy": 1, "cx": 1, "cy": 1}')]),
    "history_frames 4": lambda: (image(), TEXT + [("history_frames", "4")]),
    "steps 0": lambda: (image(), TEXT + [("steps", "0")]),
    "seed not a number": lambda: (image(), TEXT + [("seed", "abc")]),
    "unknown field": lambda: (image(), TEXT + [("colour", "blue")]),
    "robot given twice": lambda: (image(), TEXT + [("robot", "none"), ("robot", "g1_inspire")]),
    "table height in millimetres": lambda: (image(), TEXT + [("table_height", "750")]),
}


def assert_nothing_happened(redis: Redis, settings: Settings) -> None:
    assert not redis.keys("lvp:plan:*"), "a plan record was written"
    for name in QUEUES:
        assert redis.llen(f"rq:queue:{name}") == 0, f"a job was enqueued on {name}"
    store = Path(settings.store)
    assert not store.exists() or not any(store.iterdir()), "an artifact was written"


@pytest.mark.parametrize("case", list(BAD_REQUESTS))
def test_bad_multipart_request_is_a_4xx_problem(api: httpx.Client, redis: Redis, settings: Settings, case: str) -> None:
    files, data = BAD_REQUESTS[case]()
    response = post(api, files=files, data=data)
    assert 400 <= response.status_code < 500, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    problem = response.json()
    assert problem["status"] == response.status_code and problem["title"] and problem["detail"]
    assert "Traceback" not in response.text
    assert_nothing_happened(redis, settings)


@pytest.mark.parametrize(
    "case,status",
    [
        ("25 MB file", 413),
        ("30000x30000 PNG", 413),
        ("GIF", 415),
        ("1001-character instruction", 422),
        ("9 stages", 422),
        ("table height in millimetres", 422),
    ],
)
def test_status_codes(api: httpx.Client, case: str, status: int) -> None:
    files, data = BAD_REQUESTS[case]()
    assert post(api, files=files, data=data).status_code == status


def test_error_quotes_the_bad_value(api: httpx.Client) -> None:
    files, data = BAD_REQUESTS["history_frames 4"]()
    problem = post(api, files=files, data=data).json()
    assert "history_frames must be 1, 5, 9, 13, 17 or 21, got 4" in problem["detail"]
    assert problem["errors"][0]["field"] == "history_frames"


BAD_JSON = {
    "not JSON": b"{not json",
    "NaN literal": b'{"image": "data:image/jpeg;base64,AAAA", "instruction": "x", "steps": NaN}',
    "not a data URI": json.dumps({"image": "http://example.com/a.png", "instruction": "x"}).encode(),
    "bad base64": json.dumps({"image": "data:image/png;base64,@@@@", "instruction": "x"}).encode(),
    "empty instruction list": json.dumps(
        {"image": "data:image/jpeg;base64," + base64.b64encode(JPEG).decode(), "instruction": []}
    ).encode(),
    "array body": b"[1, 2, 3]",
}


@pytest.mark.parametrize("case", list(BAD_JSON))
def test_bad_json_request_is_a_4xx_problem(api: httpx.Client, redis: Redis, settings: Settings, case: str) -> None:
    response = api.post("/v1/plans", content=BAD_JSON[case], headers={"content-type": "application/json"})
    assert 400 <= response.status_code < 500, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    assert_nothing_happened(redis, settings)


def test_unsupported_content_type(api: httpx.Client, redis: Redis, settings: Settings) -> None:
    response = api.post("/v1/plans", content=b"hello", headers={"content-type": "text/plain"})
    assert response.status_code == 415
    assert_nothing_happened(redis, settings)


def test_missing_api_key_is_401(gateway, redis: Redis, settings: Settings) -> None:
    response = httpx.post(f"{gateway.url}/v1/plans", files=image() + [("instruction", (None, "x"))])
    assert response.status_code == 401
    assert response.headers["www-authenticate"] == "Bearer"
    assert_nothing_happened(redis, settings)


def test_unknown_plan_is_404_problem(api: httpx.Client) -> None:
    for path in (
        "/v1/plans/pl_00000000000000000000000000",
        "/v1/plans/../../etc/passwd",
        "/v1/plans/pl_00000000000000000000000000/video",
    ):
        response = api.get(path)
        assert response.status_code == 404, path
        assert response.headers["content-type"].startswith("application/problem+json")
