"""A job function for the time-limit test: a core that outlives its limit, run through the real run_job."""

import time

from shared.context import WorkerContext
from shared.jobs import JobContext, run_job


def _sleep(ctx: JobContext) -> None:
    for _ in range(100):
        time.sleep(0.05)
        ctx.progress(0.01)


def run(worker: WorkerContext[object], plan_id: str, job_name: str) -> dict:
    return run_job(worker, plan_id, job_name, _sleep)
