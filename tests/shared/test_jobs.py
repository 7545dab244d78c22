"""run_job keeps the plan record true: a stage past its time limit fails the plan with the stage and the reason."""

from pathlib import Path

from redis import Redis

from shared.ids import new_id
from shared.queue import enqueue_chain, queue
from shared.records import PlanRecords, now
from shared.schemas.plan import JobRef, PlanOptions, PlanSpec
from shared.settings import Settings
from shared.worker import HeartbeatWorker, worker_context


def test_stage_over_its_time_limit_fails_the_plan(redis: Redis, settings: Settings, tmp_path: Path) -> None:
    settings = settings.model_copy(update={"stage_timeout_s": 1, "job_retries": 0})
    spec = PlanSpec(
        id=new_id("pl"),
        owner="o",
        created_at=now(),
        instructions=["x", "y"],
        options=PlanOptions(),
        jobs=[JobRef(name=f"planner-{k}", queue="planner", func="tests.shared.slow_job.run", stage=k) for k in (1, 2)],
    )
    records = PlanRecords(redis)
    records.create(spec, artifacts=[])
    enqueue_chain(redis, spec, settings)
    planner = queue("planner", redis)
    HeartbeatWorker([planner], worker_context(settings, lambda _: None)).work(burst=True)
    record = records.get(spec.id)
    assert record is not None and record.status == "failed"
    assert record.error is not None and record.error.detail == "planner-1 exceeded its time limit of 1 s"
    assert record.jobs["planner-1"].status == "failed" and record.jobs["planner-2"].started_at is None
