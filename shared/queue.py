"""Queue wiring: the Redis connection, the three RQ queues, and a plan's job chain.

Jobs are referenced by dotted name, so the gateway enqueues them without importing any service. Every job takes
the same two JSON arguments, `(plan_id, job_name)`; its inputs and outputs go through the artifact store.
"""

from redis import Redis
from redis.asyncio import Redis as AsyncRedis
from redis.backoff import ExponentialBackoff
from redis.exceptions import ConnectionError, TimeoutError
from redis.retry import Retry as RedisRetry
from rq import Queue, Retry
from rq.exceptions import NoSuchJobError
from rq.job import Job, JobStatus
from rq.serializers import JSONSerializer

from shared.schemas.plan import JobRef, PlanSpec
from shared.settings import Settings

QUEUES = ("planner", "extractor", "executor")
WEBHOOK_QUEUE = "webhooks"
"""Deliveries of webhooks (shared.webhooks); served by their own worker, not needed for a plan to run."""
PLANNER_JOB = "services.planner.jobs.run_stage"
EXTRACTOR_JOB = "services.extractor.jobs.extract_plan"
EXECUTOR_JOB = "services.executor.jobs.execute_plan"
CANDIDATE_EXTRACTOR_JOB = "services.extractor.jobs.extract_candidate"
CANDIDATE_EXECUTOR_JOB = "services.executor.jobs.execute_candidate"
SELECT_JOB = "shared.selection.select_stage"
REPLAY_JOB = "services.executor.jobs.replay_plan"


def _url(settings: Settings) -> str:
    if not settings.redis_url:
        raise RuntimeError("LVP_REDIS_URL is not set (`lvp serve` sets it to an embedded Redis)")
    return settings.redis_url


RETRY_ERRORS = [ConnectionError, TimeoutError]
"""Retried for about a minute, so that a Redis restart delays commands instead of failing jobs and workers."""


def _retry() -> RedisRetry:
    return RedisRetry(ExponentialBackoff(cap=2.0, base=0.1), retries=40)


def connect(settings: Settings) -> Redis:
    return Redis.from_url(
        _url(settings), health_check_interval=30, socket_timeout=10, retry=_retry(), retry_on_error=RETRY_ERRORS
    )


def connect_async(settings: Settings) -> AsyncRedis:
    """For the gateway's read path, which runs on the event loop."""
    return AsyncRedis.from_url(_url(settings), health_check_interval=30, socket_timeout=10)


def queue(name: str, redis: Redis) -> Queue:
    return Queue(name, connection=redis, serializer=JSONSerializer)


def extraction_chain(robot: str) -> list[JobRef]:
    """Extractor, then executor and its robot replay unless the robot is `none`. Weights: shares of the progress
    bar, by typical time."""
    jobs = [JobRef(name="extractor", queue="extractor", func=EXTRACTOR_JOB, weight=0.3)]
    if robot != "none":
        jobs.append(JobRef(name="executor", queue="executor", func=EXECUTOR_JOB, weight=0.05))
        jobs.append(JobRef(name="replay", queue="executor", func=REPLAY_JOB, weight=0.1))
    return jobs


def candidate_jobs(stage: int, samples: int, robot: str) -> list[JobRef]:
    """A best-of-N stage's candidate jobs: extractor-<k>-<i> (then executor-<k>-<i> unless the robot is `none`)
    for every candidate, all waiting for planner-<k> only, so that several workers share them; then select-<k>,
    waiting for all of them."""
    jobs: list[JobRef] = []
    for i in range(1, samples + 1):
        jobs.append(
            JobRef(
                name=f"extractor-{stage}-{i}",
                queue="extractor",
                func=CANDIDATE_EXTRACTOR_JOB,
                stage=stage,
                candidate=i,
                weight=0.2,
                depends_on=[f"planner-{stage}"],
            )
        )
        if robot != "none":
            jobs.append(
                JobRef(
                    name=f"executor-{stage}-{i}",
                    queue="executor",
                    func=CANDIDATE_EXECUTOR_JOB,
                    stage=stage,
                    candidate=i,
                    weight=0.03,
                    depends_on=[f"extractor-{stage}-{i}"],
                )
            )
    last = [job.name for job in jobs if job.name.startswith("executor-" if robot != "none" else "extractor-")]
    return jobs + [
        JobRef(name=f"select-{stage}", queue="extractor", func=SELECT_JOB, stage=stage, weight=0.02, depends_on=last)
    ]


def plan_chain(num_stages: int, robot: str, samples: int = 1) -> list[JobRef]:
    """The jobs of a plan, in dependency order: planner stage 1 -> ... -> stage n -> extractor -> executor; with
    `samples` > 1 each stage's candidate jobs and select job come between it and the next stage."""
    jobs: list[JobRef] = []
    for k in range(1, num_stages + 1):
        jobs.append(JobRef(name=f"planner-{k}", queue="planner", func=PLANNER_JOB, stage=k, weight=1.0))
        if samples > 1:
            jobs += candidate_jobs(k, samples, robot)
    return jobs + extraction_chain(robot)


def rq_job_id(plan_id: str, job: JobRef) -> str:
    return f"{plan_id}-{job.name}"


def plan_job(job: Job) -> tuple[str, str] | None:
    """(plan id, job name) of an RQ job of a plan's chain; None for any other job (executions, exports)."""
    args = job.args
    if len(args) == 2 and all(isinstance(a, str) for a in args) and job.id == f"{args[0]}-{args[1]}":
        return args[0], args[1]
    return None


def enqueue_chain(redis: Redis, spec: PlanSpec, settings: Settings) -> None:
    """Enqueue every job of the plan at once, each depending on the jobs it names, else on the one before it."""
    previous: list[str] = []
    by_name = {job.name: job for job in spec.jobs}
    for job in spec.jobs:
        depends_on = previous if job.depends_on is None else [rq_job_id(spec.id, by_name[n]) for n in job.depends_on]
        timeout = settings.stage_timeout_s if job.queue == "planner" else settings.job_timeout_s
        queue(job.queue, redis).enqueue_call(
            job.func,
            args=(spec.id, job.name),
            job_id=rq_job_id(spec.id, job),
            depends_on=depends_on or None,  # type: ignore[arg-type]  # rq types the list invariantly
            timeout=timeout,
            result_ttl=settings.result_ttl_s,
            failure_ttl=settings.failed_ttl_s,
            retry=Retry(max=settings.job_retries) if settings.job_retries else None,
            description=f"{spec.id} {job.name}",
        )
        previous = [rq_job_id(spec.id, job)]


def cancel_chain(redis: Redis, spec: PlanSpec) -> None:
    """Cancel every job of the plan that has not started; a running job stops itself cooperatively."""
    for job in spec.jobs:
        try:
            rq_job = Job.fetch(rq_job_id(spec.id, job), connection=redis, serializer=JSONSerializer)
        except NoSuchJobError:  # expired or never created: nothing to cancel
            continue
        if rq_job.get_status() in (JobStatus.QUEUED, JobStatus.DEFERRED, JobStatus.SCHEDULED):
            rq_job.cancel()
