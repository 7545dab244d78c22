"""Asking an executor worker over the queue and waiting for its answer: executions and exports need the robot
models and format libraries the gateway does not import."""

from typing import Any

from redis import Redis
from rq.job import Job

from shared.errors import ExecutorFailed, Overloaded
from shared.queue import queue

ANSWER_TIMEOUT_S = 30


def ask_executor(answers: Redis, func: str, *args: object) -> dict[str, Any]:
    """The executor's answer; `answers` is the client whose reads outlast ANSWER_TIMEOUT_S."""
    job: Job = queue("executor", answers).enqueue_call(
        func, args=args, timeout=ANSWER_TIMEOUT_S, result_ttl=60, failure_ttl=3600
    )
    result = job.latest_result(timeout=ANSWER_TIMEOUT_S)
    if result is None:
        job.cancel()
        raise Overloaded(f"no executor answered within {ANSWER_TIMEOUT_S} s; try again", retry_after=10)
    if result.type != result.Type.SUCCESSFUL:
        # The job raised (or was stopped) on this request: retrying it would fail again, so no 503.
        cause = (result.exc_string or "").strip().splitlines()[-1:] or ["stopped"]
        raise ExecutorFailed(
            f"the executor could not compute commands for this request ({cause[0].split(':')[0]}); the error was logged"
        )
    if not isinstance(result.return_value, dict):
        raise ExecutorFailed(f"the executor answered {type(result.return_value).__name__}, not a document")
    return result.return_value
