"""The gateway's metrics: its requests, and the deployment's state as Redis tells it (shared.metrics says what
lives where).

Redis is read when Prometheus scrapes, so the numbers are never stale: one SCAN over the plan records (their
status only, pipelined; a kind is told by its id's prefix), and a few reads per queue.
"""

import time
from collections.abc import Iterable

from prometheus_client import CollectorRegistry, Counter, Histogram
from prometheus_client.core import GaugeMetricFamily, Metric
from prometheus_client.registry import Collector
from redis import Redis
from rq import Worker
from rq.exceptions import NoSuchJobError
from rq.job import Job
from rq.serializers import JSONSerializer

from shared.metrics import RedisCounters
from shared.queue import QUEUES, queue
from shared.records import plan_key, text
from shared.schemas.plan import Status

KINDS = {"pl": "plan", "ex": "extraction"}
STATUSES: tuple[Status, ...] = ("queued", "running", "succeeded", "failed", "canceled")
SCAN_BATCH = 1000


class DeploymentCollector(Collector):
    """Plans by kind and status, and per queue its depth, its oldest queued job's age and its workers."""

    def __init__(self, redis: Redis) -> None:
        self.redis = redis

    def collect(self) -> Iterable[Metric]:
        yield self._plans()
        depth = GaugeMetricFamily("lvp_queue_depth", "Jobs waiting in the queue for a worker.", labels=["queue"])
        oldest = GaugeMetricFamily(
            "lvp_queue_oldest_age_seconds",
            "How long the queue's oldest waiting job has waited; 0 if none.",
            labels=["queue"],
        )
        workers = GaugeMetricFamily("lvp_workers", "Workers registered on the queue (alive).", labels=["queue"])
        for name in QUEUES:
            q = queue(name, self.redis)
            depth.add_metric([name], q.count)
            oldest.add_metric([name], self._oldest_age(q.get_job_ids(0, 1)))
            workers.add_metric([name], Worker.count(queue=q))
        yield from (depth, oldest, workers)

    def _plans(self) -> GaugeMetricFamily:
        counts: dict[tuple[str, str], int] = {(kind, status): 0 for kind in KINDS.values() for status in STATUSES}
        keys = [text(k) for k in self.redis.scan_iter(match=plan_key("*"), count=SCAN_BATCH)]
        for start in range(0, len(keys), SCAN_BATCH):
            batch = keys[start : start + SCAN_BATCH]
            pipe = self.redis.pipeline(transaction=False)
            for key in batch:
                pipe.hget(key, "status")
            for key, status in zip(batch, pipe.execute(), strict=True):
                kind = KINDS.get(key.rsplit(":", 1)[1].split("_", 1)[0])
                if kind and status is not None and (kind, text(status)) in counts:
                    counts[kind, text(status)] += 1
        family = GaugeMetricFamily("lvp_plans", "Plan and extraction records by status.", labels=["kind", "status"])
        for (kind, status), n in counts.items():
            family.add_metric([kind, status], n)
        return family

    def _oldest_age(self, job_ids: list[str]) -> float:
        if not job_ids:
            return 0.0
        try:
            job = Job.fetch(job_ids[0], connection=self.redis, serializer=JSONSerializer)
        except NoSuchJobError:  # expired or just taken: the next scrape sees the next one
            return 0.0
        return max(time.time() - job.enqueued_at.timestamp(), 0.0) if job.enqueued_at else 0.0


class GatewayMetrics:
    """The gateway's registry: request counts and latencies by route template, and the collectors over Redis."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        self.requests = Counter(
            "lvp_http_requests",
            "HTTP requests answered, by route template and status.",
            ["method", "route", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "lvp_http_request_duration_seconds",
            "Time from a request's arrival to the end of its answer, by route template.",
            ["method", "route"],
            buckets=(0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30),
            registry=self.registry,
        )

    def watch(self, redis: Redis) -> None:
        """Read the deployment's state from `redis` at every scrape (once the gateway has its clients)."""
        self.registry.register(DeploymentCollector(redis))
        self.registry.register(RedisCounters(redis))

    def observe(self, method: str, route: str, status: int, seconds: float) -> None:
        self.requests.labels(method, route, str(status)).inc()
        self.latency.labels(method, route).observe(seconds)
