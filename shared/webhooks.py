"""Webhook events of a plan: which transition sends which event, the per-key signing secret, the delivery queue.

Whoever makes a transition (a job in shared.jobs, the gateway's cancel route) calls `notify`, which only enqueues:
a `Delivery` on the `webhooks` queue, carrying the status document as it was at that moment. The delivery worker
(services.gateway.webhook_worker) sends it; RQ retries a failed attempt after `retry_intervals`, exponentially
growing, for up to LVP_WEBHOOK_RETRY_WINDOW_S. Each message is enqueued once per plan and event (a Redis key
claims it), so two jobs ending together send one `stage` event, and a retried job sends no second `start`.
"""

import logging

from pydantic import Field
from redis import Redis
from redis.exceptions import RedisError
from rq import Retry

from shared.metrics import count, counted
from shared.plan_view import plan_json
from shared.queue import WEBHOOK_QUEUE, queue
from shared.records import PlanRecord, PlanRecords
from shared.schemas.common import Contract
from shared.schemas.plan import JobRef, PlanSpec, WebhookEvent
from shared.settings import Settings
from shared.webhook_signing import new_secret

log = logging.getLogger("lvp.webhooks")

DELIVER_JOB = "services.gateway.webhook_delivery.deliver"


class Delivery(Contract):
    """One webhook message: what the delivery job sends, the same on every attempt."""

    id: str = Field(description="The message's webhook-id: msg_<plan id>_<event>[_<stage>].")
    plan_id: str
    owner: str = Field(description="Digest of the plan owner's API key: whose secret signs it.")
    url: str
    event: WebhookEvent
    stage: str | None = Field(None, description="For `stage` events: planner-<k>, extractor or executor.")
    body: str = Field(description="The plan's status document (GET /v1/plans/{id}) when the event happened.")


def secret_key(owner: str) -> str:
    return f"lvp:webhook-secret:{owner}"


def secret_for(redis: Redis, owner: str) -> str:
    """The owner's signing secret, created on first use (anonymous callers share the deployment's one)."""
    redis.set(secret_key(owner), new_secret(), nx=True)
    value = redis.get(secret_key(owner))
    assert value is not None
    return value.decode() if isinstance(value, bytes) else str(value)


def retry_intervals(base_s: int, window_s: int) -> list[int]:
    """Seconds before each retry: base, 2 base, 4 base, ..., the last one cut so that the retries end at
    `window_s` after the first attempt."""
    intervals: list[int] = []
    total, step = 0, max(base_s, 1)
    while total < window_s:
        intervals.append(min(step, window_s - total))
        total += intervals[-1]
        step *= 2
    return intervals


def count_attempt(redis: Redis, outcome: str) -> None:
    count(redis, "lvp_webhook_attempts", outcome=outcome)


def attempt_counts(redis: Redis) -> dict[str, int]:
    """Delivery attempts so far by outcome: delivered, failed (to be retried or given up), refused."""
    return {outcome: n for (outcome,), n in counted(redis, "lvp_webhook_attempts").items()}


def _group(spec: PlanSpec, job: JobRef) -> tuple[str, list[str]]:
    """The stage that `job` belongs to, and the names of all its jobs: planner stage k with its candidates' and
    select job, else the extraction (extractor) or execution (executor and replay)."""
    if job.stage is not None:
        return f"planner-{job.stage}", [j.name for j in spec.jobs if j.stage == job.stage]
    return job.queue, [j.name for j in spec.jobs if j.stage is None and j.queue == job.queue]


def _stage_ended(record: PlanRecord, job: JobRef) -> str | None:
    stage, names = _group(record.spec, job)
    return stage if all(record.jobs[name].status == "succeeded" for name in names) else None


def notify(redis: Redis, settings: Settings, spec: PlanSpec, job: JobRef | None = None, started: bool = False) -> None:
    """Enqueue the webhook events of a transition of `spec`'s plan that its webhook asks for: `start` when a job
    just started (`started`; sent for the plan's first), `stage` once all jobs of `job`'s stage have succeeded,
    `completed` once the plan has ended. Call it after the transition's write. Never raises for Redis trouble: a
    lost webhook must not fail the job that made the transition."""
    if spec.webhook is None or (job is not None and job not in spec.jobs):  # a job beside the chain: no event
        return
    wanted = set(spec.webhook.events)
    if not (wanted & ({"start"} if started else {"stage", "completed"})):
        return
    try:
        record = PlanRecords(redis).get(spec.id)
        if record is None:
            return
        if started:
            _enqueue(redis, settings, record, "start")
            return
        if "stage" in wanted and job is not None and (stage := _stage_ended(record, job)):
            _enqueue(redis, settings, record, "stage", stage)
        if "completed" in wanted and record.finished:
            _enqueue(redis, settings, record, "completed")
    except RedisError:
        log.exception("plan %s: a webhook could not be enqueued", spec.id)


def _enqueue(
    redis: Redis, settings: Settings, record: PlanRecord, event: WebhookEvent, stage: str | None = None
) -> None:
    """Enqueue one message, unless it already was (it is claimed once per plan, event and stage)."""
    spec = record.spec
    assert spec.webhook is not None
    msg_id = f"msg_{spec.id}_{event}" + (f"_{stage}" if stage else "")
    if not redis.set(f"lvp:webhook-sent:{msg_id}", 1, nx=True, ex=settings.webhook_retry_window_s + 3600):
        return
    delivery = Delivery(
        id=msg_id,
        plan_id=spec.id,
        owner=spec.owner,
        url=spec.webhook.url,
        event=event,
        stage=stage,
        body=plan_json(record).decode(),
    )
    intervals = retry_intervals(settings.webhook_backoff_s, settings.webhook_retry_window_s)
    queue(WEBHOOK_QUEUE, redis).enqueue_call(
        DELIVER_JOB,
        args=(delivery.model_dump(mode="json"),),
        job_id=msg_id,
        timeout=int(settings.webhook_timeout_s) + 30,
        result_ttl=settings.result_ttl_s,
        failure_ttl=settings.failed_ttl_s,
        retry=Retry(max=len(intervals), interval=intervals),
        description=f"{spec.id} webhook {event}" + (f" {stage}" if stage else ""),
    )
