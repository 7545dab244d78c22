"""What every job function shares: start, progress, cancel, success and failure, written to the plan record.

A service's job function is `def job(plan_id: str, job_name: str) -> dict` and hands its core to `run_job`:

    def run_stage(plan_id: str, job_name: str) -> dict:
        return run_job(plan_id, job_name, _generate_stage)

Cancel and progress are cooperative: the core calls `ctx.progress(f)` between frames or steps, which raises
JobCanceled once the plan was canceled. Workers never fork, so this is the only way a running job stops.
"""

import logging
import time
from collections.abc import Callable
from typing import Any

from redis import Redis
from rq import get_current_job
from rq.job import Job
from rq.timeouts import JobTimeoutException

from shared.errors import JobCanceled, LVPError
from shared.records import PlanRecord, PlanRecords, now
from shared.schemas.common import Problem
from shared.schemas.plan import JobRef, JobState, Phase
from shared.settings import get_settings
from shared.store import LocalStore, open_store

log = logging.getLogger("lvp.jobs")

PHASES: dict[str, Phase] = {"planner": "planning", "extractor": "extracting", "executor": "executing"}
PROGRESS_INTERVAL_S = 0.2


def problem_for(error: LVPError, instance: str) -> Problem:
    return Problem(type=f"/problems/{error.slug}", title=error.title, status=error.status, detail=error.detail,
                   instance=instance)


def publish_artifacts(store: LocalStore, records: PlanRecords, plan_id: str) -> None:
    """Rewrite the manifest and the record's artifact list after a job wrote its outputs."""
    manifest = store.write_manifest(plan_id)
    records.set_artifacts(plan_id, [a.name for a in manifest.artifacts] + ["manifest.json"])


class JobContext:
    """Handle on one running job of one plan."""

    def __init__(self, records: PlanRecords, store: LocalStore, record: PlanRecord, job: JobRef) -> None:
        self.records = records
        self.store = store
        self.record = record
        self.spec = record.spec
        self.job = job
        self.state = record.jobs[job.name]
        self._last_write = 0.0

    @property
    def plan_id(self) -> str:
        return self.spec.id

    @property
    def is_last(self) -> bool:
        return self.spec.jobs[-1].name == self.job.name

    def start(self, backend: str | None) -> None:
        self.state = self.state.model_copy(
            update={"status": "running", "progress": 0.0, "started_at": now(), "finished_at": None,
                    "attempts": self.state.attempts + 1, "backend": backend, "error": None}
        )
        if self.records.set_state(self.plan_id, "running", PHASES[self.job.queue], jobs=[self.state]) in (
            "canceled", "failed", "succeeded"
        ):
            raise JobCanceled(f"plan {self.plan_id} ended before {self.job.name} started")

    def progress(self, fraction: float) -> None:
        """Report progress in 0..1 (written at most every 0.2 s); raises JobCanceled if the plan was canceled."""
        if self.records.status(self.plan_id) == "canceled":
            raise JobCanceled(f"plan {self.plan_id} was canceled")
        fraction = min(max(fraction, 0.0), 1.0)
        tick = time.monotonic()
        if tick - self._last_write >= PROGRESS_INTERVAL_S or fraction >= 1.0:
            self._last_write = tick
            self.state = self.state.model_copy(update={"progress": fraction})
            self.records.set_job(self.plan_id, self.state)

    def publish_artifacts(self) -> None:
        publish_artifacts(self.store, self.records, self.plan_id)

    def succeed(self) -> None:
        self.state = self.state.model_copy(update={"status": "succeeded", "progress": 1.0, "finished_at": now()})
        if self.is_last:
            self.records.set_state(self.plan_id, "succeeded", "done", jobs=[self.state])
        else:
            self.records.set_job(self.plan_id, self.state)

    def end(self, status: str, problem: Problem | None = None) -> None:
        """End the job `canceled` or `failed`; a failure fails the plan with `problem`."""
        self.state = self.state.model_copy(update={"status": status, "finished_at": now(), "error": problem})
        if status == "failed":
            self.records.set_state(self.plan_id, "failed", self.record.phase, error=problem, jobs=[self.state])
        else:
            self.records.set_job(self.plan_id, self.state, force=True)


def current_connection() -> Redis:
    current = get_current_job()
    if current is None:
        raise RuntimeError("run_job must run inside an RQ job")
    return current.connection


def run_job(plan_id: str, job_name: str, core: Callable[[JobContext], None], backend: str | None = None) -> dict:
    """Run `core` as job `job_name` of plan `plan_id`, keeping the plan record true whatever happens."""
    settings = get_settings()
    records = PlanRecords(current_connection())
    record = records.get(plan_id)
    if record is None or record.finished:
        return {"plan_id": plan_id, "job": job_name, "status": "skipped"}
    job = next(j for j in record.spec.jobs if j.name == job_name)
    ctx = JobContext(records, open_store(settings.store), record, job)
    instance = f"/v1/plans/{plan_id}"
    try:
        ctx.start(backend)
        core(ctx)
        ctx.publish_artifacts()
        ctx.succeed()
        return {"plan_id": plan_id, "job": job_name, "status": "succeeded"}
    except JobCanceled:
        ctx.end("canceled")
        return {"plan_id": plan_id, "job": job_name, "status": "canceled"}
    except LVPError as error:
        ctx.end("failed", problem_for(error, instance))
        return {"plan_id": plan_id, "job": job_name, "status": "failed"}
    except JobTimeoutException:
        limit = get_current_job().timeout  # type: ignore[union-attr]  # run_job runs only inside an RQ job
        ctx.end("failed", Problem(type="/problems/time-limit", title="Time limit exceeded", status=504,
                                  detail=f"{job_name} exceeded its time limit of {limit} s", instance=instance))
        return {"plan_id": plan_id, "job": job_name, "status": "failed"}
    except Exception:
        log.exception("job %s of plan %s crashed", job_name, plan_id)
        rq_job = get_current_job()
        if rq_job is not None and (rq_job.retries_left or 0) > 0:
            records.set_job(plan_id, ctx.state.model_copy(update={"status": "queued"}))
        else:
            ctx.end("failed", Problem(type="/problems/internal", title="Internal error", status=500,
                                      detail=f"{job_name} failed unexpectedly; see the worker's log",
                                      instance=instance))
        raise


def on_job_failure(job: Job, connection: Redis, exc_type: Any, exc: Any, tb: Any) -> None:
    """RQ failure callback, for failures the job could not record itself (its worker died)."""
    plan_id, job_name = job.args
    records = PlanRecords(connection)
    record = records.get(plan_id)
    if record is None or record.finished:
        return
    state = record.jobs[job_name]
    if (job.retries_left or 0) > 0:
        records.set_job(plan_id, state.model_copy(update={"status": "queued"}))
        return
    problem = Problem(type="/problems/worker-lost", title="Worker lost", status=500, instance=f"/v1/plans/{plan_id}",
                      detail=f"{job_name} was abandoned by its worker {state.attempts} time(s)")
    records.set_state(plan_id, "failed", record.phase, error=problem,
                      jobs=[state.model_copy(update={"status": "failed", "finished_at": now(), "error": problem})])
