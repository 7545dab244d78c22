"""Artifact downloads work the same on every store (a folder, S3 on radosgw): whole, by Range (one and several),
HEAD, 304 on a matching ETag, 416 beyond the end, all over real HTTP; with `LVP_S3_PRESIGN=true` the gateway
redirects to a presigned URL that serves the same bytes from the S3 server itself."""

import os
from collections.abc import Iterator
from contextlib import contextmanager

import httpx
import pytest
from redis import Redis

from shared.records import PlanRecords
from shared.settings import Settings
from shared.store import open_store
from tests.conftest import API_KEY, Gateway
from tests.gateway.test_plan_chain import submit
from tests.s3 import s3_settings

NAME = "stages/1/video.mp4"
DATA = os.urandom(3 * 2**20 + 17)  # several of the response's 64 KiB chunks, and a short last one


@pytest.fixture(params=["local", "s3"])
def store_settings(request: pytest.FixtureRequest, settings: Settings) -> Settings:
    return settings if request.param == "local" else s3_settings(settings)


@contextmanager
def serve(settings: Settings) -> Iterator[httpx.Client]:
    with (
        Gateway(settings) as gateway,
        httpx.Client(base_url=gateway.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=30) as client,
    ):
        yield client


@pytest.fixture
def plan(store_settings: Settings, redis: Redis) -> Iterator[tuple[httpx.Client, str]]:
    """A plan submitted through the gateway on the store, with a large artifact written and listed."""
    with serve(store_settings) as client:
        plan_id = submit(client, 1).json()["id"]
        open_store(store_settings, redis).put(plan_id, NAME, DATA)
        PlanRecords(redis).set_artifacts(plan_id, ["input.png", NAME])
        yield client, plan_id
    store = open_store(store_settings, redis)
    for plan_id in store.plan_ids():
        store.delete_plan(plan_id)


def test_downloads_whole_by_range_and_conditional(plan: tuple[httpx.Client, str]) -> None:
    client, plan_id = plan
    path = f"/v1/plans/{plan_id}/artifacts/{NAME}"
    whole = client.get(path)
    assert whole.status_code == 200 and whole.content == DATA
    assert whole.headers["content-type"] == "video/mp4" and whole.headers["accept-ranges"] == "bytes"
    assert int(whole.headers["content-length"]) == len(DATA)
    assert client.get(f"/v1/plans/{plan_id}/artifacts/input.png").content.startswith(b"\x89PNG")

    part = client.get(path, headers={"Range": "bytes=70000-2100000"})
    assert part.status_code == 206 and part.content == DATA[70000:2100001]
    assert part.headers["content-range"] == f"bytes 70000-2100000/{len(DATA)}"
    tail = client.get(path, headers={"Range": "bytes=-100"})
    assert tail.status_code == 206 and tail.content == DATA[-100:]
    several = client.get(path, headers={"Range": "bytes=0-9,3000000-3000009"})
    assert several.status_code == 206 and several.headers["content-type"].startswith("multipart/byteranges")
    assert DATA[:10] in several.content and DATA[3000000:3000010] in several.content

    head = client.head(path)
    assert head.status_code == 200 and head.content == b"" and head.headers["etag"] == whole.headers["etag"]
    again = client.get(path, headers={"If-None-Match": whole.headers["etag"]})
    assert again.status_code == 304 and again.content == b""
    beyond = client.get(path, headers={"Range": f"bytes={len(DATA)}-"})
    assert beyond.status_code == 416 and beyond.headers["content-type"] == "application/problem+json"
    assert beyond.headers["content-range"] == f"bytes */{len(DATA)}"


def test_presigned_downloads_redirect_to_the_s3_server(settings: Settings, redis: Redis) -> None:
    presigned = s3_settings(settings, s3_presign=True, s3_presign_ttl_s=60)
    with serve(presigned) as client:
        plan_id = submit(client, 1).json()["id"]
        open_store(presigned, redis).put(plan_id, NAME, DATA)
        PlanRecords(redis).set_artifacts(plan_id, ["input.png", NAME])
        answer = client.get(f"/v1/plans/{plan_id}/artifacts/{NAME}")
        assert answer.status_code == 307, answer.text
        location = answer.headers["location"]
        assert presigned.s3_endpoint_url and location.startswith(presigned.s3_endpoint_url)
        assert httpx.get(location, timeout=30).content == DATA
        assert httpx.get(location, headers={"Range": "bytes=5-9"}, timeout=30).content == DATA[5:10]
        assert client.get(f"/v1/plans/{plan_id}/artifacts/nothing.mp4").status_code == 404
        open_store(presigned, redis).delete_plan(plan_id)
