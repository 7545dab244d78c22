"""GET /v1/plans/{id}/events over real HTTP: the current status at once, each write as it happens (woken by its
update message, well before the cache's age bound), the end of the stream once the plan is terminal and no job is
running, or when it is deleted, and the status route's errors before any stream starts."""

import time

import httpx
from redis import Redis

from cli.client import status_events
from services.gateway.record_cache import MAX_AGE_S
from shared.records import PlanRecords
from tests.conftest import OTHER_KEY, Gateway
from tests.gateway.test_plan_chain import submit

PROMPT_S = MAX_AGE_S / 2
"""A write's event arrives well within this: the update message woke the stream, not its periodic read."""


def test_a_stream_shows_each_write_and_ends_at_the_terminal_status(api: httpx.Client, redis: Redis) -> None:
    plan = submit(api, 1).json()
    records = PlanRecords(redis)
    with api.stream("GET", f"/v1/plans/{plan['id']}/events") as response:
        assert response.status_code == 200
        assert response.headers["content-type"].startswith("text/event-stream")
        stream = status_events(response)
        first = next(stream)
        assert first["id"] == plan["id"] and first["status"] == "queued"
        state = records.get(plan["id"]).jobs["planner-1"]
        for progress in (0.25, 0.5):
            written = time.monotonic()
            records.set_state(
                plan["id"],
                "running",
                "planning",
                jobs=[state.model_copy(update={"status": "running", "progress": progress})],
            )
            event = next(stream)
            assert time.monotonic() - written < PROMPT_S
            assert event["status"] == "running" and event["stages"][0]["progress"] == progress
        assert api.post(f"/v1/plans/{plan['id']}/cancel").status_code == 202
        event = next(stream)
        assert (event["status"], event["stages"][0]["status"]) == ("canceled", "running")
        # The stream waits for the running job to end, as its worker writes at its next frame or step.
        records.set_job(plan["id"], state.model_copy(update={"status": "canceled"}), force=True)
        assert [(e["status"], e["stages"][0]["status"]) for e in stream] == [("canceled", "canceled")]


def test_a_finished_plan_streams_its_final_status_and_ends(api: httpx.Client) -> None:
    plan = submit(api, 2).json()
    api.post(f"/v1/plans/{plan['id']}/cancel")
    with api.stream("GET", f"/v1/plans/{plan['id']}/events") as response:
        (event,) = status_events(response)
    # The cancel wrote the plan and its queued jobs in one step.
    assert event["status"] == "canceled" and {s["status"] for s in event["stages"]} == {"canceled"}


def test_a_deleted_plan_ends_its_stream(api: httpx.Client, redis: Redis) -> None:
    plan = submit(api, 1).json()
    records = PlanRecords(redis)
    with api.stream("GET", f"/v1/plans/{plan['id']}/events") as response:
        stream = status_events(response)
        assert next(stream)["status"] == "queued"
        records.delete(records.get(plan["id"]).spec)
        assert list(stream) == []


def test_errors_come_before_any_stream(api: httpx.Client, gateway: Gateway) -> None:
    plan = submit(api, 1).json()
    cases = [
        (api.get("/v1/plans/pl_doesnotexist0000000000/events"), 404),
        (api.get(f"/v1/extractions/{plan['id']}/events"), 404),  # a plan is not an extraction
        (
            httpx.get(f"{gateway.url}/v1/plans/{plan['id']}/events", headers={"Authorization": f"Bearer {OTHER_KEY}"}),
            404,
        ),  # another owner's
        (httpx.get(f"{gateway.url}/v1/plans/{plan['id']}/events"), 401),
    ]
    for response, status in cases:
        assert response.status_code == status, response.text
        assert response.headers["content-type"] == "application/problem+json"
