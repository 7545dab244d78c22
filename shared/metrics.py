"""Prometheus metrics: what every process shares.

Where a metric lives:
- Facts Redis already holds, or events any worker may notice (a job retried, a worker lost, a time limit), are
  counted in Redis (`count`, one hash) and exposed by the gateway's `/metrics` along with queue depths, the oldest
  queued job's age, workers alive and plans by status (services.gateway.metrics). So one scrape of the gateway
  tells the state of the whole deployment, across hosts.
- What a worker measures itself (job durations per stage kind, planner step time, extraction frames per second,
  IK time, the GPU's memory and utilisation) lives in that worker's process, in `WorkerMetrics`, served on its own
  port `LVP_METRICS_PORT` (`serve`): one scrape target per worker, which works wherever the worker runs (RQ's
  multiprocess mode would need a folder shared by all processes, so one host). A restarted worker starts its
  histograms from zero, which Prometheus's `rate()` expects of a counter.

Both answer only `Authorization: Bearer <LVP_METRICS_KEY>` when that is set.
"""

import hmac
import json
import logging
import re
import sys
import threading
from collections.abc import Callable, Iterable, Iterator
from contextlib import suppress
from typing import Any
from wsgiref.simple_server import WSGIRequestHandler, make_server

from prometheus_client import CollectorRegistry, Histogram, make_wsgi_app
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, Metric
from prometheus_client.exposition import ThreadingWSGIServer
from prometheus_client.registry import Collector
from redis import Redis

log = logging.getLogger("lvp.metrics")

COUNTS = "lvp:metrics:counts"
"""Redis hash of the deployment's event counters: field `<name> <labels as JSON>`, value the count."""

COUNTERS: dict[str, tuple[str, tuple[str, ...]]] = {
    "lvp_job_retries": ("Job attempts that failed or lost their worker and were queued again.", ("queue",)),
    "lvp_job_worker_lost": ("Jobs failed because their worker stopped heartbeating and no retry was left.", ("queue",)),
    "lvp_job_time_limit": ("Jobs failed for running past their time limit.", ("queue",)),
    "lvp_webhook_attempts": ("Webhook delivery attempts by outcome: delivered, failed, refused.", ("outcome",)),
}
"""Each event counter's help text and labels."""


def counted(redis: Redis, name: str) -> dict[tuple[str, ...], int]:
    """The counts of event counter `name` so far, by its labels' values (in COUNTERS' order)."""
    raw: dict[bytes, bytes] = redis.hgetall(COUNTS)  # type: ignore[assignment]  # the sync client answers a dict
    found: dict[tuple[str, ...], int] = {}
    for field, value in raw.items():
        field_name, _, labels_json = field.decode().partition(" ")
        if field_name == name:
            labels: dict[str, str] = json.loads(labels_json)
            found[tuple(labels[k] for k in COUNTERS[name][1])] = int(value)
    return found


def count(redis: Redis, name: str, **labels: str) -> None:
    """Add one to event counter `name` (one of COUNTERS) with `labels`, in Redis."""
    try:
        redis.hincrby(COUNTS, f"{name} {json.dumps(labels, sort_keys=True)}", 1)
    except Exception:  # a metric must never fail the job that it counts
        log.warning("counting %s failed", name, exc_info=True)


class RedisCounters(Collector):
    """The event counters of COUNTS, as Prometheus counters."""

    def __init__(self, redis: Redis) -> None:
        self.redis = redis

    def collect(self) -> Iterable[Metric]:
        for name, (help_text, label_names) in COUNTERS.items():
            family = CounterMetricFamily(name, help_text, labels=list(label_names))
            for values, value in sorted(counted(self.redis, name).items()):
                family.add_metric(list(values), value)
            yield family


def job_kind(job_name: str) -> str:
    """The stage kind of a job, a bounded label: its name up to the first `-` or `/` (planner-2 -> planner,
    extractor-1-3 -> extractor, replay -> replay, export-mcap -> export, executions/2/commands.json ->
    executions)."""
    return re.split(r"[-/]", job_name, maxsplit=1)[0]


IK_KINDS = {"executor", "executions"}
"""Jobs that run the executor's alignment and IK: a plan's (or candidate's) and a re-planned execution."""


class WorkerMetrics:
    """What one worker process measures, in its own registry."""

    def __init__(self, queue_name: str) -> None:
        self.queue = queue_name
        self.registry = CollectorRegistry()
        self.job_seconds = Histogram(
            "lvp_job_duration_seconds",
            "Wall time of one job attempt, by stage kind and outcome.",
            ["queue", "kind", "outcome"],
            buckets=(0.1, 0.5, 1, 2.5, 5, 10, 30, 60, 120, 300, 600, 1800, 3600),
            registry=self.registry,
        )
        self.planner_step_seconds = Histogram(
            "lvp_planner_step_seconds",
            "Time between two progress reports of a planner stage: one denoising step (lvp) or frame (stub).",
            buckets=(0.001, 0.01, 0.05, 0.1, 0.5, 1, 2.5, 5, 10, 30, 60),
            registry=self.registry,
        )
        self.extraction_fps = Histogram(
            "lvp_extraction_frames_per_second",
            "Video frames an extractor job processed per second of its run.",
            buckets=(0.5, 1, 2, 5, 10, 20, 30, 60, 120),
            registry=self.registry,
        )
        self.ik_seconds = Histogram(
            "lvp_ik_seconds",
            "Wall time of an executor job (alignment, IK, retiming, collision checks) for one trajectory.",
            buckets=(0.01, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30),
            registry=self.registry,
        )

    def watch_gpu(self) -> None:
        """Report the GPU when this process loaded torch (the lvp planner: shared never imports it itself)."""
        if (torch := sys.modules.get("torch")) is not None:
            self.registry.register(GpuCollector(torch.cuda))

    def job_done(self, job_name: str, outcome: str, seconds: float, frames: int | None = None) -> None:
        kind = job_kind(job_name)
        self.job_seconds.labels(self.queue, kind, outcome).observe(seconds)
        if outcome != "succeeded":
            return
        if kind == "extractor" and frames and seconds > 0:
            self.extraction_fps.observe(frames / seconds)
        elif kind in IK_KINDS:
            self.ik_seconds.observe(seconds)


class GpuCollector(Collector):
    """Memory and utilisation of every CUDA device this process sees; nothing without CUDA."""

    def __init__(self, torch_cuda: Any) -> None:
        self.cuda = torch_cuda

    def collect(self) -> Iterator[Metric]:
        if not self.cuda.is_available():
            return
        allocated = GaugeMetricFamily(
            "lvp_gpu_memory_allocated_bytes", "CUDA memory held by tensors.", labels=["device"]
        )
        reserved = GaugeMetricFamily(
            "lvp_gpu_memory_reserved_bytes", "CUDA memory the allocator holds.", labels=["device"]
        )
        total = GaugeMetricFamily("lvp_gpu_memory_total_bytes", "The device's memory.", labels=["device"])
        busy = GaugeMetricFamily("lvp_gpu_utilization_ratio", "Share of time a kernel ran (NVML).", labels=["device"])
        for index in range(self.cuda.device_count()):
            device = str(index)
            allocated.add_metric([device], self.cuda.memory_allocated(index))
            reserved.add_metric([device], self.cuda.memory_reserved(index))
            total.add_metric([device], self.cuda.get_device_properties(index).total_memory)
            with suppress(Exception):  # NVML (pynvml) missing: memory is still told
                busy.add_metric([device], self.cuda.utilization(index) / 100)
        yield from (allocated, reserved, total, busy)


def authorized(header: str, key: str) -> bool:
    """Whether an Authorization header carries the metrics key (always, when none is set)."""
    return not key or hmac.compare_digest(header.encode(), f"Bearer {key}".encode())


class _QuietHandler(WSGIRequestHandler):
    def log_message(self, format: str, *args: Any) -> None:  # the base class's name
        pass


def serve(registry: CollectorRegistry, host: str, port: int, key: str) -> Callable[[], None] | None:
    """Serve `registry` on http://host:port/metrics from a thread; returns the server's stop function, or None
    (logged) when the port cannot be bound, which must not keep the worker from working."""
    metrics_app = make_wsgi_app(registry)

    def guarded(environ: dict[str, Any], start_response: Any) -> Iterable[bytes]:
        if not authorized(environ.get("HTTP_AUTHORIZATION", ""), key):
            start_response("401 Unauthorized", [("WWW-Authenticate", "Bearer"), ("Content-Type", "text/plain")])
            return [b"send LVP_METRICS_KEY as Authorization: Bearer <key>\n"]
        return metrics_app(environ, start_response)

    try:
        server = make_server(host, port, guarded, ThreadingWSGIServer, handler_class=_QuietHandler)
    except OSError as exc:
        log.warning("metrics not served on %s:%d: %s", host, port, exc)
        return None
    threading.Thread(target=server.serve_forever, name="lvp-metrics", daemon=True).start()
    return server.shutdown
