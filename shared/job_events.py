"""What a worker tells about each job attempt: one structured log line per transition (started, and how it
ended), and the worker's job metrics (shared.metrics.WorkerMetrics).

Every line carries the plan's id, the job, its attempt, the worker and the request id of the request that created
the plan (`spec.request_id`), so one grep of that id follows a plan from the gateway's access line through every
job. shared.jobs calls `started`, `progressed` and `ended` at its transitions, and `worker_lost` when a job is
abandoned for good, and nothing else here.
"""

import logging
import time
from dataclasses import dataclass, field
from typing import Any

from shared.logs import event
from shared.metrics import WorkerMetrics, job_kind
from shared.schemas.plan import PlanSpec

log = logging.getLogger("lvp.jobs")


@dataclass
class JobEvents:
    """The transitions of one attempt of one job, as the worker `worker` runs it."""

    spec: PlanSpec
    job: str
    worker: str
    metrics: WorkerMetrics | None = None
    attempt: int = 0
    frames: int | None = None
    """Video frames the job processed, when it tells (the extractor's), for the frames-per-second metric."""
    _started: float = field(default_factory=time.monotonic)
    _last_progress: float | None = None

    def fields(self) -> dict[str, Any]:
        return {
            "plan_id": self.spec.id,
            "job": self.job,
            "attempt": self.attempt,
            "worker": self.worker,
            "request_id": self.spec.request_id,
        }

    def started(self, attempt: int) -> None:
        self.attempt = attempt
        self._started = self._last_progress = time.monotonic()
        event(log, "job started", **self.fields())

    def progressed(self) -> None:
        """A progress report: a planner's denoising step (lvp) or frame (stub) ended."""
        tick = time.monotonic()
        if self.metrics is not None and self._last_progress is not None and job_kind(self.job) == "planner":
            self.metrics.planner_step_seconds.observe(tick - self._last_progress)
        self._last_progress = tick

    def ended(self, outcome: str, level: int = logging.INFO) -> None:
        """`outcome`: succeeded, failed, canceled, retried (a crash with retries left), superseded or skipped."""
        seconds = time.monotonic() - self._started
        event(log, "job ended", level, **self.fields(), outcome=outcome, duration_s=round(seconds, 3))
        if self.metrics is not None and outcome != "skipped":
            self.metrics.job_done(self.job, outcome, seconds, self.frames)


def worker_lost(spec: PlanSpec, job: str, attempts: int, worker: str) -> None:
    """The line of a job failed for good because its worker stopped heartbeating (told by another worker)."""
    lost = JobEvents(spec, job, worker, attempt=attempts)
    event(log, "job ended", logging.ERROR, **lost.fields(), outcome="worker-lost")
