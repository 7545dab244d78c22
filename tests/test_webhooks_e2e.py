"""Webhooks end to end: a plan run by the real stack (gateway, planner, extractor and webhooks worker processes)
sends its start, stage and completed events to a receiver on 127.0.0.1, each signed with the key's secret."""

import json
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from cli.stack import SERVICES, Stack, free_port
from shared.webhook_signing import verify
from tests.conftest import API_KEY
from tests.images import scene
from tests.webhook_receiver import Receiver


@pytest.fixture
def receiver() -> Iterator[Receiver]:
    running = Receiver()
    yield running
    running.close()


@pytest.fixture
def stack(redis_url: str, redis: object, tmp_path: Path) -> Iterator[Stack]:
    env = {
        "LVP_REDIS_URL": redis_url,
        "LVP_STORE": str(tmp_path / "store"),
        "LVP_API_KEYS": API_KEY,
        "LVP_WEBHOOK_ALLOW_PRIVATE": "true",
        "LVP_WEBHOOK_BACKOFF_S": "1",
    }
    services = {name: SERVICES[name] for name in ("gateway", "planner", "extractor", "webhooks")}
    with Stack(env=env, port=free_port(), data=tmp_path / "stack", services=services) as running:
        yield running


def test_a_plan_sends_signed_start_stage_and_completed_events(stack: Stack, receiver: Receiver) -> None:
    api = httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=30)
    parts = [("image", ("scene.jpg", scene(), "image/jpeg")), ("instruction", (None, "pick up the cup"))]
    parts += [(k, (None, v)) for k, v in {"robot": "none", "seed": "3", "steps": "4"}.items()]
    parts += [("webhook", (None, receiver.url("/lvp"))), ("webhook_events", (None, "start,stage,completed"))]
    response = api.post("/v1/plans", files=parts)
    assert response.status_code == 202, response.text
    plan_id = response.json()["id"]
    deadline = time.monotonic() + 180
    while (plan := api.get(f"/v1/plans/{plan_id}").json())["status"] not in ("succeeded", "failed", "canceled"):
        assert time.monotonic() < deadline, plan
        time.sleep(0.2)
    assert plan["status"] == "succeeded", plan
    receiver.wait(lambda: any(r.headers.get("lvp-event") == "completed" for r in receiver.received))
    time.sleep(1)  # nothing more comes

    secret = api.get("/v1/webhook-secret").json()["secret"]
    for message in receiver.received:
        verify(secret, message.headers, message.body)
    events = [(m.headers["lvp-event"], m.headers.get("lvp-stage")) for m in receiver.received]
    assert sorted(events, key=str) == sorted(
        [("start", None), ("stage", "planner-1"), ("stage", "extractor"), ("completed", None)], key=str
    ), events
    assert events[0] == ("start", None)
    bodies = {event: json.loads(m.body) for (event, _), m in zip(events, receiver.received, strict=True)}
    assert bodies["start"]["id"] == plan_id and bodies["start"]["status"] == "running"
    assert bodies["completed"] == plan, "the completed event carries the final status document"
    assert {m.headers["webhook-id"] for m in receiver.received} == {
        f"msg_{plan_id}_start",
        f"msg_{plan_id}_stage_planner-1",
        f"msg_{plan_id}_stage_extractor",
        f"msg_{plan_id}_completed",
    }
