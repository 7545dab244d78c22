"""The status route's record cache: a worker's write shows on the next poll (its update message drops the cached
record long before the cache's own age bound), a deleted plan is gone, and an entry is never served past
MAX_AGE_S even when no message comes."""

import time

import httpx
from redis import Redis

from services.gateway.record_cache import MAX_AGE_S
from shared.records import PlanRecords, plan_key
from tests.gateway.test_plan_chain import submit

FRESH_WITHIN_S = MAX_AGE_S / 4


def poll_until(api: httpx.Client, plan_id: str, done, within_s: float) -> float:
    """Seconds until GET /v1/plans/{id} satisfies `done`; fails after `within_s`."""
    started = time.monotonic()
    while True:
        response = api.get(f"/v1/plans/{plan_id}")
        if done(response):
            return time.monotonic() - started
        assert time.monotonic() - started < within_s, response.text
        time.sleep(0.002)


def test_a_workers_write_shows_on_the_next_polls(api: httpx.Client, redis: Redis) -> None:
    plan = submit(api, 1).json()
    for _ in range(20):  # the record is cached now
        assert api.get(f"/v1/plans/{plan['id']}").json()["stages"][0]["progress"] == 0
    records = PlanRecords(redis)
    state = records.get(plan["id"]).jobs["planner-1"]
    for progress in (0.25, 0.5, 0.75):
        records.set_state(
            plan["id"],
            "running",
            "planning",
            jobs=[state.model_copy(update={"status": "running", "progress": progress})],
        )
        poll_until(
            api, plan["id"], lambda r, progress=progress: r.json()["stages"][0]["progress"] == progress, FRESH_WITHIN_S
        )


def test_a_deleted_plan_is_gone_at_once(api: httpx.Client, redis: Redis) -> None:
    plan = submit(api, 1).json()
    assert api.get(f"/v1/plans/{plan['id']}").status_code == 200
    records = PlanRecords(redis)
    records.delete(records.get(plan["id"]).spec)
    poll_until(api, plan["id"], lambda r: r.status_code == 404, FRESH_WITHIN_S)


def test_a_write_without_its_message_shows_within_the_age_bound(api: httpx.Client, redis: Redis) -> None:
    plan = submit(api, 1).json()
    assert api.get(f"/v1/plans/{plan['id']}").json()["phase"] == "queued"
    redis.hset(plan_key(plan["id"]), "phase", "planning")  # behind the records' back: no update message
    waited = poll_until(api, plan["id"], lambda r: r.json()["phase"] == "planning", MAX_AGE_S + 0.5)
    assert waited > FRESH_WITHIN_S / 2  # it was served from the cache meanwhile
