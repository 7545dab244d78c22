"""Worker entry point shared by the three services: set up once, then run jobs in this process.

`run_worker(queue, setup)` reads the settings (the only place a worker does), builds the worker context
(shared.context: Redis, records, store, and `setup(settings)`'s result, the service's core) once, and serves the
queue. Jobs are enqueued by function path with JSON arguments only, `(plan_id, job_name)` for a plan's chain, so
the context cannot travel with them; the worker passes it instead: `HeartbeatWorker` runs every job as a
`ContextJob`, which calls the job function as `func(context, *args)`. So a job function's first parameter is the
context, as in arq, and nothing process-wide stands between a job and its settings or store: two workers with
different contexts can share a process (tests do).

Failures a job could not record itself (its worker died, or it crashed past its retries) are written to the plan
record by the worker's exception handler (shared.jobs.on_job_failure, with the worker's context), which RQ calls
after a job fails in this worker and for every abandoned job its registry cleanups find.

RQ's SimpleWorker runs each job in the worker process itself, never in a forked child: a planner keeps its model
(and CUDA context) loaded across jobs, and cancel/progress are cooperative (see shared.jobs).

Without a forked child nothing heartbeats while a job runs, so a SIGKILLed worker's job would look alive until its
whole time limit passed. `HeartbeatWorker` keeps the running job's registry entry alive from a thread, for
`LVP_HEARTBEAT_TTL_S` at a time; and every worker reaps its queue's started-job registry as often, so a job whose
worker died is retried (or failed, once out of retries) within about twice that TTL, by any surviving or
restarted worker.

Every cleanup of a queue's registries, the reaper's and RQ's own periodic one, holds one Redis lock per queue:
two cleanups of one abandoned job would each retry it, enqueuing it twice (a freshly restarted worker runs both at
once), and the job would run twice. Its attempts are fenced anyway (shared.jobs); the lock saves the wasted run.
"""

import logging
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

from redis.exceptions import LockError
from redis.lock import Lock
from rq import SimpleWorker
from rq.executions import Execution
from rq.intermediate_queue import IntermediateQueue
from rq.job import Job
from rq.queue import Queue
from rq.registry import StartedJobRegistry
from rq.serializers import JSONSerializer
from rq.timeouts import TimerDeathPenalty
from rq.worker import WorkerStatus

from shared.context import WorkerContext
from shared.jobs import on_job_failure
from shared.queue import connect, queue
from shared.records import PlanRecords
from shared.settings import Settings, get_settings
from shared.store import open_store

log = logging.getLogger("lvp.worker")
REAP_LOCK_TIMEOUT_S = 30
Core = TypeVar("Core")


class ContextJob(Job):
    """An RQ job run with its worker's context as the function's first argument."""

    context: WorkerContext[object] | None = None
    """Set by the worker on the job it is about to run; jobs fetched elsewhere (registries, the gateway) lack it."""

    def _execute(self) -> Any:
        if self.context is None:
            raise RuntimeError(f"job {self.id} was handed to no worker context")
        return self.func(self.context, *self.args, **self.kwargs)


class HeartbeatWorker(SimpleWorker):
    """Serves `queues` with `context`; see the module docstring."""

    def __init__(self, queues: list[Queue], context: WorkerContext[object]) -> None:
        super().__init__(
            queues,
            connection=context.redis,
            serializer=JSONSerializer,
            job_class=ContextJob,
            exception_handlers=[self.record_failure],
        )
        self.context = context
        self.heartbeat_ttl_s = context.settings.heartbeat_ttl_s

    def record_failure(self, job: Job, *exc_info: object) -> None:
        """RQ exception handler: the plan record learns of failures the job did not record (shared.jobs)."""
        on_job_failure(self.context, job)

    def get_heartbeat_ttl(self, job: Job, working_time: float = 0.0) -> int:
        return self.heartbeat_ttl_s

    def reaping(self) -> Lock:
        """The lock of every cleanup of this worker's queues; it expires by itself should its holder die."""
        return self.connection.lock(
            f"lvp:reaping:{','.join(self.queue_names())}",
            timeout=REAP_LOCK_TIMEOUT_S,
            blocking_timeout=REAP_LOCK_TIMEOUT_S,
        )

    def clean_registries(self) -> None:
        """RQ's periodic maintenance, under the reaper's lock."""
        try:
            with self.reaping():
                super().clean_registries()  # type: ignore[no-untyped-call]  # rq leaves it unannotated
        except LockError:  # another cleanup held it all along, or it expired under us: the next round catches up
            log.warning("cleaning the registries of %s skipped: lock not held", self.queue_names())

    def execute_job(self, job: Job, queue: Queue) -> None:
        if isinstance(job, ContextJob):  # always: the worker dequeues as its job_class
            job.context = self.context
        execution = self.prepare_execution(job)
        done = threading.Event()
        beat = threading.Thread(target=self._beat, args=(job, execution, done), daemon=True)
        beat.start()
        try:
            self.perform_job(job, queue, execution)
        finally:
            done.set()
            beat.join()
        self.set_state(WorkerStatus.IDLE)

    def _beat(self, job: Job, execution: Execution, done: threading.Event) -> None:
        while not done.wait(self.heartbeat_ttl_s / 3):
            try:
                self.maintain_heartbeats(job, execution)
            except Exception:  # a missed beat only shortens the lease; the next one retries
                log.warning("heartbeat for job %s failed", job.id, exc_info=True)


def reap(worker: HeartbeatWorker) -> None:
    """Retry or fail the jobs whose worker stopped heartbeating, and the jobs a worker took from the queue but died
    before starting (RQ's intermediate queue; those wait a minute there first)."""
    with worker.reaping():
        for q in worker.queues:
            # A job's RQ failure callback, should it have one, runs here, off the main thread: its time limit must
            # not use SIGALRM. The plan record learns of the abandoned job from the worker's handler.
            StartedJobRegistry(queue=q, death_penalty_class=TimerDeathPenalty).cleanup(
                exception_handlers=[worker.record_failure]
            )
            IntermediateQueue(q.key, connection=q.connection).cleanup(worker, q)


def _reap_forever(worker: HeartbeatWorker, interval_s: float) -> None:
    while True:
        try:
            reap(worker)
        except Exception:  # Redis briefly away, or the lock not held: the next round catches up
            log.warning("reaping %s failed", worker.queue_names(), exc_info=True)
        time.sleep(interval_s)


def worker_context(settings: Settings, setup: Callable[[Settings], Core]) -> WorkerContext[Core]:
    """Everything a worker's jobs share, built once: Redis, the records on it, the store, the service's core."""
    redis = connect(settings)
    return WorkerContext(
        settings=settings,
        redis=redis,
        records=PlanRecords(redis),
        store=open_store(settings, redis),
        core=setup(settings),
    )


def run_worker(queue_name: str, setup: Callable[[Settings], object]) -> None:
    """A worker process's entry point: build its context from the settings, then serve `queue_name`."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    context = worker_context(get_settings(), setup)
    worker = HeartbeatWorker([queue(queue_name, context.redis)], context)
    threading.Thread(target=_reap_forever, args=(worker, context.settings.heartbeat_ttl_s / 3), daemon=True).start()
    worker.work(with_scheduler=False, logging_level="WARNING")
