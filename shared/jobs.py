"""What every job function shares: start, progress, cancel, success and failure, written to the plan record.

A service's job function takes the worker's context (shared.context) first, then the two arguments every job of a
plan's chain is enqueued with, and hands its core to `run_job`:

    def run_stage(worker: WorkerContext[PlannerBackend], plan_id: str, job_name: str) -> dict:
        return run_job(worker, plan_id, job_name, partial(_generate_stage, backend=worker.core))

The core gets this attempt's `JobContext` (`ctx`). A job beside the chain (an execution asked for over HTTP once
the plan has a trajectory) goes through `run_job` too, named for the artifact it adds: see `SideJobContext`.

Cancel and progress are cooperative: the core calls `ctx.progress(f)` between frames or steps, which raises
JobCanceled once the plan was canceled. Workers never fork, so this is the only way a running job stops.

Effects are exactly once. A job may run twice at the same time: RQ retries a job whose worker stopped heartbeating,
and a worker that was only paused (overloaded, stopped) goes on running it. So each run is an attempt with its own
number, taken when it starts (shared.records.Fence); the core writes its outputs through `ctx.put`, and every write
of an attempt (record or artifact) lands only while it is the job's latest attempt and the plan has not ended. An
older attempt stops at its next write with Superseded, having written nothing more. A job that already succeeded
never runs again, and a job starts only once the jobs it depends on have succeeded in the record.
"""

import logging
import time
from collections.abc import Callable, Collection
from typing import Any

from rq import get_current_job
from rq.job import Job
from rq.timeouts import JobTimeoutException

from shared.context import WorkerContext
from shared.errors import InsufficientStorage, JobCanceled, LVPError, Superseded
from shared.job_events import JobEvents, worker_lost
from shared.metrics import count
from shared.queue import plan_job, rq_job_id
from shared.records import Fence, PlanRecord, PlanRecords, now
from shared.schemas.common import Problem
from shared.schemas.plan import JobRef, JobState, Phase
from shared.store import MANIFEST, Store
from shared.webhooks import notify

log = logging.getLogger("lvp.jobs")

PHASES: dict[str, Phase] = {"planner": "planning", "extractor": "extracting", "executor": "executing"}
PROGRESS_INTERVAL_S = 0.2
INPUTS_POLL_S = 0.5


def problem_for(error: LVPError, instance: str) -> Problem:
    return Problem(
        type=f"/problems/{error.slug}", title=error.title, status=error.status, detail=error.detail, instance=instance
    )


def publish_artifacts(
    store: Store,
    records: PlanRecords,
    plan_id: str,
    changed: Collection[str] | None = None,
    fence: Fence | None = None,
) -> None:
    """Rewrite the manifest and the record's artifact list after files were written (`changed`; None: any).
    Call it holding the plan's lock."""
    manifest = store.write_manifest(plan_id, changed)
    records.set_artifacts(plan_id, [a.name for a in manifest.artifacts] + [MANIFEST], fence=fence)


class JobContext:
    """Handle on one attempt of one job of one plan."""

    def __init__(
        self, records: PlanRecords, store: Store, record: PlanRecord, job: JobRef, depends_on: Collection[str] = ()
    ) -> None:
        self.records = records
        self.store = store
        self.record = record
        self.spec = record.spec
        self.job = job
        self.depends_on = depends_on
        self.state = record.jobs.get(job.name) or JobState(name=job.name)
        self.fence = Fence(job.name, self.state.attempts)
        self._last_write = 0.0
        self.events = JobEvents(record.spec, job.name, worker="")
        """Its log lines and metrics (shared.job_events); run_job names the worker and gives its metrics."""

    @property
    def plan_id(self) -> str:
        return self.spec.id

    @property
    def is_last(self) -> bool:
        return self.spec.jobs[-1].name == self.job.name

    def inputs_ready(self) -> bool:
        """Wait until the jobs this one depends on have succeeded in the record; False if the plan ends first.
        Normally they have when RQ starts this job; they have not when an older attempt of one of them ran to
        its end after a newer attempt took over, which makes RQ start this job early."""
        while True:
            record = self.records.get(self.plan_id)
            if record is None or record.finished:
                return False
            if all(record.jobs[name].status == "succeeded" for name in self.depends_on):
                return True
            time.sleep(INPUTS_POLL_S)

    def start(self, backend: str | None) -> bool:
        """Begin a new attempt, which makes every older attempt of this job stale. False (nothing written) when
        the plan has ended or the job already succeeded."""
        with self.store.lock(self.plan_id):
            record = self.records.get(self.plan_id)
            if record is None or record.finished or record.jobs[self.job.name].status == "succeeded":
                return False
            self.fence = Fence(self.job.name, self.records.attempt(self.plan_id, self.job.name) + 1)
            self.state = record.jobs[self.job.name].model_copy(
                update={
                    "status": "running",
                    "progress": 0.0,
                    "started_at": now(),
                    "finished_at": None,
                    "attempts": self.fence.attempt,
                    "backend": backend,
                    "error": None,
                }
            )
            self.records.set_state(
                self.plan_id, "running", PHASES[self.job.queue], jobs=[self.state], fence=self.fence, starts=True
            )
        return True

    def progress(self, fraction: float) -> None:
        """Report progress in 0..1 (written at most every 0.2 s); raises JobCanceled if the plan was canceled and
        Superseded if a newer attempt started."""
        if self.records.status(self.plan_id) == "canceled":
            raise JobCanceled(f"plan {self.plan_id} was canceled")
        self.events.progressed()
        fraction = min(max(fraction, 0.0), 1.0)
        tick = time.monotonic()
        if tick - self._last_write >= PROGRESS_INTERVAL_S or fraction >= 1.0:
            self._last_write = tick
            self.state = self.state.model_copy(update={"progress": fraction})
            self.records.set_job(self.plan_id, self.state, fence=self.fence)

    def put(self, name: str, data: bytes) -> None:
        """Write output artifact `name` and list it in the manifest and the record, only while this attempt is the
        job's latest and the plan runs (else Superseded or JobCanceled, and nothing is written)."""
        with self.store.lock(self.plan_id):
            if self.records.attempt(self.plan_id, self.job.name) != self.fence.attempt:
                raise self.fence.stale(self.plan_id)
            if self.records.status(self.plan_id) != "running":
                raise JobCanceled(f"plan {self.plan_id} ended before {self.job.name} wrote {name}")
            self.store.put(self.plan_id, name, data)
            publish_artifacts(self.store, self.records, self.plan_id, changed=[name], fence=self.fence)

    def succeed(self) -> None:
        self.state = self.state.model_copy(update={"status": "succeeded", "progress": 1.0, "finished_at": now()})
        with self.store.lock(self.plan_id):
            if self.is_last:
                self.records.set_state(self.plan_id, "succeeded", "done", jobs=[self.state], fence=self.fence)
            else:
                self.records.set_job(self.plan_id, self.state, fence=self.fence)

    def end(self, status: str, problem: Problem | None = None) -> None:
        """End the job `canceled` or `failed`; a failure fails the plan with `problem`."""
        self.state = self.state.model_copy(update={"status": status, "finished_at": now(), "error": problem})
        with self.store.lock(self.plan_id):
            if status == "failed":
                self.records.set_state(
                    self.plan_id, "failed", self.record.phase, error=problem, jobs=[self.state], fence=self.fence
                )
            else:
                self.records.set_job(self.plan_id, self.state, force=True, fence=self.fence)


class SideJobContext(JobContext):
    """A job beside the plan's chain: it adds artifacts to the plan whatever its status and never changes the
    plan's state. Its attempts are not fenced (each writes its own artifact) and its ending, a failure's problem
    included, is its RQ result only."""

    def inputs_ready(self) -> bool:
        return True

    def start(self, backend: str | None) -> bool:
        self.state = self.state.model_copy(update={"status": "running", "started_at": now(), "backend": backend})
        return True

    def progress(self, fraction: float) -> None:
        self.state = self.state.model_copy(update={"progress": min(max(fraction, 0.0), 1.0)})

    def put(self, name: str, data: bytes) -> None:
        with self.store.lock(self.plan_id):
            self.store.put(self.plan_id, name, data)
            publish_artifacts(self.store, self.records, self.plan_id, changed=[name])

    def succeed(self) -> None:
        self.state = self.state.model_copy(update={"status": "succeeded", "progress": 1.0, "finished_at": now()})

    def end(self, status: str, problem: Problem | None = None) -> None:
        self.state = self.state.model_copy(update={"status": status, "finished_at": now(), "error": problem})


def run_job(
    worker: WorkerContext[object],
    plan_id: str,
    job_name: str,
    core: Callable[[JobContext], None],
    backend: str | None = None,
) -> dict[str, Any]:
    """Run `core` as a new attempt of job `job_name` of plan `plan_id`, keeping the plan record true whatever
    happens. A `job_name` outside the plan's chain runs as a job beside it (SideJobContext). Returns how it ended:
    {"plan_id", "job", "status"}, and "problem" when it failed with one."""
    rq_job = get_current_job()
    if rq_job is None:
        raise RuntimeError("run_job must run inside an RQ job")
    skipped = {"plan_id": plan_id, "job": job_name, "status": "skipped"}
    record = worker.records.get(plan_id)
    if record is None:
        return skipped
    job = next((j for j in record.spec.jobs if j.name == job_name), None)
    ctx: JobContext
    if job is None:
        side = JobRef.model_validate({"name": job_name, "queue": rq_job.origin, "func": rq_job.func_name})
        ctx = SideJobContext(worker.records, worker.store, record, side)
    elif record.finished:
        return skipped
    else:
        rq_ids = {rq_job_id(plan_id, j): j.name for j in record.spec.jobs}
        depends_on = [rq_ids[i] for i in rq_job.dependency_ids if i in rq_ids]
        ctx = JobContext(worker.records, worker.store, record, job, depends_on)
    ctx.events = JobEvents(record.spec, job_name, worker=rq_job.worker_name or "", metrics=worker.metrics)
    try:
        status = _attempt(worker, ctx, core, backend)
    except Superseded as stale:
        log.warning("%s; it stops and writes nothing more", stale.detail)
        status = "superseded"
    finally:
        notify(worker.redis, worker.settings, record.spec, ctx.job)
    if status != "skipped":
        ctx.events.ended(status, logging.INFO if status == "succeeded" else logging.WARNING)
    result: dict[str, Any] = {"plan_id": plan_id, "job": job_name, "status": status}
    if status == "failed" and ctx.state.error is not None:
        result["problem"] = ctx.state.error.model_dump(exclude_none=True)
    return result


def _attempt(
    worker: WorkerContext[object], ctx: JobContext, core: Callable[[JobContext], None], backend: str | None
) -> str:
    """One attempt; returns how it ended. Superseded passes through: a stale attempt writes no ending."""
    instance = ctx.spec.path
    try:
        if not (ctx.inputs_ready() and ctx.start(backend)):
            return "skipped"
        ctx.events.started(ctx.fence.attempt)
        notify(worker.redis, worker.settings, ctx.spec, ctx.job, started=True)
        core(ctx)
        ctx.succeed()
        return "succeeded"
    except Superseded:
        raise
    except JobCanceled:
        ctx.end("canceled")
        return "canceled"
    except LVPError as error:
        ctx.end("failed", problem_for(error, instance))
        return "failed"
    except JobTimeoutException:
        limit = get_current_job().timeout  # type: ignore[union-attr]  # run_job runs only inside an RQ job
        count(ctx.records.redis, "lvp_job_time_limit", queue=ctx.job.queue)
        ctx.end(
            "failed",
            Problem(
                type="/problems/time-limit",
                title="Time limit exceeded",
                status=504,
                detail=f"{ctx.job.name} exceeded its time limit of {limit} s",
                instance=instance,
            ),
        )
        return "failed"
    except Exception:
        log.exception("job %s of plan %s crashed", ctx.job.name, ctx.plan_id)
        rq_job = get_current_job()
        if rq_job is not None and (rq_job.retries_left or 0) > 0:
            ctx.records.set_job(ctx.plan_id, ctx.state.model_copy(update={"status": "queued"}), fence=ctx.fence)
            ctx.events.ended("retried", logging.ERROR)
        else:
            ctx.events.ended("failed", logging.ERROR)
            ctx.end(
                "failed",
                Problem(
                    type="/problems/internal",
                    title="Internal error",
                    status=500,
                    detail=f"{ctx.job.name} failed unexpectedly; see the worker's log",
                    instance=instance,
                ),
            )
        raise


def on_job_failure(worker: WorkerContext[object], job: Job) -> None:
    """After any failure of a job of a plan's chain, for those the job could not record itself (its worker died,
    or it crashed): the worker's exception handler (shared.worker), called before RQ retries or fails the job."""
    ids = plan_job(job)
    if ids is None:
        return
    plan_id, job_name = ids
    records = worker.records
    record = records.get(plan_id)
    if record is None or record.finished or job_name not in record.jobs or record.jobs[job_name].status == "succeeded":
        return
    state = record.jobs[job_name]
    if (job.retries_left or 0) > 0:
        records.set_job(plan_id, state.model_copy(update={"status": "queued"}))
        count(worker.redis, "lvp_job_retries", queue=job.origin)
        return
    count(worker.redis, "lvp_job_worker_lost", queue=job.origin)
    worker_lost(record.spec, job_name, state.attempts, job.worker_name or "")
    problem = Problem(
        type="/problems/worker-lost",
        title="Worker lost",
        status=500,
        instance=record.spec.path,
        detail=f"{job_name} was abandoned by its worker {state.attempts} time(s)",
    )
    store = worker.store
    with store.lock(plan_id):
        try:  # the lost attempt may have died between writing a file and listing it
            publish_artifacts(store, records, plan_id)
        except InsufficientStorage:
            log.warning("plan %s: no space left to rewrite its manifest", plan_id)
        records.set_state(
            plan_id,
            "failed",
            record.phase,
            error=problem,
            jobs=[state.model_copy(update={"status": "failed", "finished_at": now(), "error": problem})],
        )
    notify(worker.redis, worker.settings, record.spec)
