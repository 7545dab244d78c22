"""run_job keeps the plan record true: a stage past its time limit fails the plan with the stage and the reason,
and tells it: its log lines, the worker's job metrics, the deployment's time-limit counter."""

import logging
from pathlib import Path

import pytest
from redis import Redis

from shared.ids import new_id
from shared.logs import FIELDS
from shared.metrics import RedisCounters, WorkerMetrics
from shared.queue import enqueue_chain, queue
from shared.records import PlanRecords, now
from shared.schemas.plan import JobRef, PlanOptions, PlanSpec
from shared.settings import Settings
from shared.worker import HeartbeatWorker, worker_context


def test_stage_over_its_time_limit_fails_the_plan(
    redis: Redis, settings: Settings, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.INFO, logger="lvp.jobs")
    settings = settings.model_copy(update={"stage_timeout_s": 1, "job_retries": 0})
    spec = PlanSpec(
        id=new_id("pl"),
        owner="o",
        created_at=now(),
        instructions=["x", "y"],
        options=PlanOptions(),
        request_id="req-1",
        jobs=[JobRef(name=f"planner-{k}", queue="planner", func="tests.shared.slow_job.run", stage=k) for k in (1, 2)],
    )
    records = PlanRecords(redis)
    records.create(spec, artifacts=[])
    enqueue_chain(redis, spec, settings)
    planner = queue("planner", redis)
    metrics = WorkerMetrics("planner")
    HeartbeatWorker([planner], worker_context(settings, lambda _: None, metrics)).work(burst=True)
    record = records.get(spec.id)
    assert record is not None and record.status == "failed"
    assert record.error is not None and record.error.detail == "planner-1 exceeded its time limit of 1 s"
    assert record.jobs["planner-1"].status == "failed" and record.jobs["planner-2"].started_at is None

    lines = [getattr(r, FIELDS) | {"msg": r.getMessage()} for r in caplog.records if r.name == "lvp.jobs"]
    assert [(x["msg"], x["job"], x.get("outcome")) for x in lines] == [
        ("job started", "planner-1", None),
        ("job ended", "planner-1", "failed"),
    ]
    assert all(x["plan_id"] == spec.id and x["request_id"] == "req-1" and x["attempt"] == 1 for x in lines)
    assert (
        metrics.registry.get_sample_value(
            "lvp_job_duration_seconds_count", {"queue": "planner", "kind": "planner", "outcome": "failed"}
        )
        == 1
    )
    [time_limits] = [m for m in RedisCounters(redis).collect() if m.name == "lvp_job_time_limit"]
    assert [(s.labels, s.value) for s in time_limits.samples] == [({"queue": "planner"}, 1)]
