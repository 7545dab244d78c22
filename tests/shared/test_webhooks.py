"""Which transition enqueues which webhook event, once each, on the real Redis; and the retry schedule."""

import json

from redis import Redis
from rq.job import Job
from rq.serializers import JSONSerializer

from shared.queue import WEBHOOK_QUEUE, plan_chain
from shared.records import PlanRecords, now
from shared.schemas.plan import JobState, PlanOptions, PlanSpec, Webhook
from shared.settings import Settings
from shared.webhooks import Delivery, notify, retry_intervals


def test_retries_double_until_the_window_then_stop_at_its_end() -> None:
    assert retry_intervals(30, 86400) == [30, 60, 120, 240, 480, 960, 1920, 3840, 7680, 15360, 30720, 24990]
    assert sum(retry_intervals(30, 86400)) == 86400
    assert retry_intervals(1, 3) == [1, 2]
    assert retry_intervals(5, 3) == [3]


def best_of_two(redis: Redis, events: list[str]) -> PlanSpec:
    spec = PlanSpec(
        id="pl_01hzzzzzzzzzzzzzzzzzzzzzzz",
        owner="o",
        created_at=now(),
        instructions=["a"],
        options=PlanOptions(samples=2, seed=1),
        jobs=plan_chain(1, "franka_panda", samples=2),
        webhook=Webhook(url="https://example.com/h", events=events),  # type: ignore[arg-type]
    )
    PlanRecords(redis).create(spec, artifacts=[])
    return spec


def enqueued(redis: Redis) -> list[str]:
    return [i.decode() for i in redis.lrange(f"rq:queue:{WEBHOOK_QUEUE}", 0, -1)]


def succeed(redis: Redis, settings: Settings, spec: PlanSpec, name: str) -> None:
    PlanRecords(redis).set_job(spec.id, JobState(name=name, status="succeeded", progress=1.0))
    notify(redis, settings, spec, next(j for j in spec.jobs if j.name == name))


def test_a_stage_event_waits_for_all_of_its_stages_jobs(redis: Redis, settings: Settings) -> None:
    spec = best_of_two(redis, ["start", "stage", "completed"])
    records = PlanRecords(redis)
    records.set_state(spec.id, "running", "planning")
    notify(redis, settings, spec, spec.jobs[0], started=True)
    notify(redis, settings, spec, spec.jobs[0], started=True)  # a second job's start: no second start event
    assert enqueued(redis) == [f"msg_{spec.id}_start"]
    order = ["planner-1", "extractor-1-1", "executor-1-1", "extractor-1-2", "executor-1-2"]
    for name in order:
        succeed(redis, settings, spec, name)
    assert len(enqueued(redis)) == 1, "stage 1 has not ended before its select job"
    succeed(redis, settings, spec, "select-1")
    succeed(redis, settings, spec, "select-1")  # its retry, or a twin job finishing at once: sent once
    assert enqueued(redis)[1:] == [f"msg_{spec.id}_stage_planner-1"]
    succeed(redis, settings, spec, "extractor")
    succeed(redis, settings, spec, "executor")
    assert enqueued(redis)[2:] == [f"msg_{spec.id}_stage_extractor"]
    records.set_state(spec.id, "succeeded", "done", jobs=[JobState(name="replay", status="succeeded")])
    notify(redis, settings, spec, spec.jobs[-1])
    assert enqueued(redis)[3:] == [f"msg_{spec.id}_stage_executor", f"msg_{spec.id}_completed"]
    last = Delivery.model_validate(Job.fetch(enqueued(redis)[-1], connection=redis, serializer=JSONSerializer).args[0])
    assert (last.event, last.stage, json.loads(last.body)["status"]) == ("completed", None, "succeeded")
    stage = Delivery.model_validate(Job.fetch(enqueued(redis)[1], connection=redis, serializer=JSONSerializer).args[0])
    assert (stage.event, stage.stage) == ("stage", "planner-1")


def test_only_the_events_asked_for_are_sent(redis: Redis, settings: Settings) -> None:
    spec = best_of_two(redis, ["completed"])
    notify(redis, settings, spec, spec.jobs[0], started=True)
    for job in spec.jobs[:-1]:
        succeed(redis, settings, spec, job.name)
    assert enqueued(redis) == []
    PlanRecords(redis).set_state(spec.id, "failed", "executing")
    notify(redis, settings, spec, spec.jobs[-1])
    notify(redis, settings, spec)  # the gateway's cancel, racing the failure: still one completed event
    assert enqueued(redis) == [f"msg_{spec.id}_completed"]


def test_a_plan_without_webhook_enqueues_nothing(redis: Redis, settings: Settings) -> None:
    spec = best_of_two(redis, ["completed"]).model_copy(update={"webhook": None})
    PlanRecords(redis).set_state(spec.id, "failed", "planning")
    notify(redis, settings, spec)
    assert enqueued(redis) == []
