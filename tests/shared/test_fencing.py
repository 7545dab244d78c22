"""Job attempts are fenced (shared.jobs, shared.records): once a newer attempt of a job started, an older one can
write nothing, neither to the record nor to the store; a succeeded job never runs again; nothing a job writes lands
once its plan has ended."""

import pytest
from redis import Redis
from rq.job import Job

from shared.errors import JobCanceled, Superseded
from shared.ids import new_id
from shared.jobs import JobContext
from shared.queue import enqueue_chain, queue, rq_job_id
from shared.records import PlanRecords, now
from shared.schemas.manifest import Manifest
from shared.schemas.plan import JobRef, PlanOptions, PlanSpec
from shared.settings import Settings
from shared.store import Store, open_store
from shared.worker import HeartbeatWorker, worker_context

VIDEO = "stages/1/video.mp4"


def attempt(records: PlanRecords, store: Store, plan_id: str) -> JobContext:
    record = records.get(plan_id)
    assert record is not None
    return JobContext(records, store, record, record.spec.jobs[0])


@pytest.fixture
def plan(redis: Redis, settings: Settings) -> tuple[PlanRecords, Store, str]:
    spec = PlanSpec(
        id=new_id("pl"),
        owner="o",
        created_at=now(),
        instructions=["x"],
        options=PlanOptions(),
        jobs=[JobRef(name="planner-1", queue="planner", func="unused", stage=1)],
    )
    records, store = PlanRecords(redis), open_store(settings, redis)
    store.put(spec.id, "input.png", b"png")
    records.create(spec, artifacts=["input.png"])
    return records, store, spec.id


def test_an_older_attempt_writes_nothing_once_a_newer_one_started(plan: tuple[PlanRecords, Store, str]) -> None:
    records, store, plan_id = plan
    first = attempt(records, store, plan_id)
    assert first.start("stub")
    first.put(VIDEO, b"first")
    second = attempt(records, store, plan_id)
    assert second.start("stub") and second.fence.attempt == 2
    before = records.redis.hgetall(f"lvp:plan:{plan_id}")
    for write in (
        lambda: first.progress(0.5),
        lambda: first.put(VIDEO, b"stale"),
        first.succeed,
        lambda: first.end("failed"),
    ):
        with pytest.raises(Superseded):
            write()
    assert records.redis.hgetall(f"lvp:plan:{plan_id}") == before
    assert store.get(plan_id, VIDEO) == b"first"

    second.put(VIDEO, b"second")
    second.succeed()
    record = records.get(plan_id)
    assert record is not None and record.status == "succeeded" and record.jobs["planner-1"].attempts == 2
    manifest = Manifest.model_validate_json(store.get(plan_id, "manifest.json"))
    assert [a.name for a in manifest.artifacts] == ["input.png", VIDEO]
    assert record.artifacts == ["input.png", VIDEO, "manifest.json"]


def test_a_succeeded_job_never_runs_again_and_an_ended_plan_takes_no_writes(
    plan: tuple[PlanRecords, Store, str],
) -> None:
    records, store, plan_id = plan
    only = attempt(records, store, plan_id)
    assert only.start("stub")
    only.succeed()
    assert not attempt(records, store, plan_id).start("stub")
    with pytest.raises(JobCanceled):
        only.put("late.json", b"{}")
    assert not store.exists(plan_id, "late.json")
    assert records.attempt(plan_id, "planner-1") == 1


def test_a_job_delivered_twice_runs_once(redis: Redis, settings: Settings) -> None:
    """Two reapers retrying the same abandoned job enqueue it twice; the second delivery must not run it again
    (the extractor of issue 14 ran a third time beside the executor and rewrote trajectory.json)."""
    spec = PlanSpec(
        id=new_id("pl"),
        owner="o",
        created_at=now(),
        instructions=["x"],
        options=PlanOptions(),
        jobs=[
            JobRef(name="extractor", queue="extractor", func="tests.shared.put_job.run"),
            JobRef(name="executor", queue="executor", func="tests.shared.put_job.run"),
        ],
    )
    records, store = PlanRecords(redis), open_store(settings, redis)
    records.create(spec, artifacts=[])
    enqueue_chain(redis, spec, settings)
    extractor = queue("extractor", redis)
    context = worker_context(settings, lambda _: None)
    HeartbeatWorker([extractor], context).work(burst=True)
    before = records.get(spec.id)
    assert before is not None and before.jobs["extractor"].status == "succeeded"
    written = (store.stat(spec.id, "out.txt").modified, store.get(spec.id, "manifest.json"))

    extractor.enqueue_job(
        Job.fetch(rq_job_id(spec.id, spec.jobs[0]), connection=redis, serializer=extractor.serializer)
    )
    HeartbeatWorker([extractor], context).work(burst=True)
    after = records.get(spec.id)
    assert after is not None and after.jobs["extractor"] == before.jobs["extractor"]
    assert (store.stat(spec.id, "out.txt").modified, store.get(spec.id, "manifest.json")) == written
