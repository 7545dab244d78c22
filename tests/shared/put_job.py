"""A job function for the fencing tests: a core that writes one output naming its attempt, through the real
run_job."""

from shared.context import WorkerContext
from shared.jobs import JobContext, run_job


def _write(ctx: JobContext) -> None:
    ctx.put("out.txt", f"attempt {ctx.fence.attempt}".encode())


def run(worker: WorkerContext[object], plan_id: str, job_name: str) -> dict:
    return run_job(worker, plan_id, job_name, _write)
