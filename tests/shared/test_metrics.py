"""A worker's own metrics server (shared.metrics.serve) over real HTTP: the Prometheus text of its registry, the
metrics key when one is set; a port in use does not stop the worker; GPU metrics only with CUDA."""

import httpx
import torch
from prometheus_client.parser import text_string_to_metric_families

from cli.stack import free_port
from shared.metrics import GpuCollector, WorkerMetrics, job_kind, serve


def test_a_worker_serves_its_job_metrics_behind_the_key() -> None:
    metrics = WorkerMetrics("extractor")
    metrics.job_done("extractor-1-2", "succeeded", 4.0, frames=98)
    metrics.job_done("executor", "failed", 0.5)
    port = free_port()
    stop = serve(metrics.registry, "127.0.0.1", port, key="scrape-secret")
    assert stop is not None
    try:
        for headers in ({}, {"Authorization": "Bearer wrong"}):
            refused = httpx.get(f"http://127.0.0.1:{port}/metrics", headers=headers)
            assert refused.status_code == 401 and refused.headers["www-authenticate"] == "Bearer"
        answer = httpx.get(f"http://127.0.0.1:{port}/metrics", headers={"Authorization": "Bearer scrape-secret"})
        assert answer.status_code == 200
        samples = {
            (s.name, tuple(sorted(s.labels.items()))): s.value
            for family in text_string_to_metric_families(answer.text)
            for s in family.samples
        }
        done = (("kind", "extractor"), ("outcome", "succeeded"), ("queue", "extractor"))
        assert samples["lvp_job_duration_seconds_count", done] == 1
        assert samples["lvp_job_duration_seconds_sum", done] == 4.0
        assert samples["lvp_extraction_frames_per_second_sum", ()] == 98 / 4.0
        assert samples["lvp_ik_seconds_count", ()] == 0  # a failed executor job measures no IK time
    finally:
        stop()


def test_a_port_in_use_is_logged_not_raised() -> None:
    port = free_port()
    first = serve(WorkerMetrics("planner").registry, "127.0.0.1", port, key="")
    assert first is not None
    try:
        assert serve(WorkerMetrics("planner").registry, "127.0.0.1", port, key="") is None
    finally:
        first()


def test_gpu_metrics_only_with_cuda() -> None:
    families = {family.name for family in GpuCollector(torch.cuda).collect()}
    if torch.cuda.is_available():
        assert {"lvp_gpu_memory_allocated_bytes", "lvp_gpu_memory_total_bytes"} <= families
    else:  # the CPU build of the test environment
        assert families == set()


def test_job_kinds_are_a_bounded_label() -> None:
    names = [
        "planner-3",
        "extractor-1-4",
        "executor-2-1",
        "select-2",
        "replay",
        "export-mcap",
        "executions/7/commands.json",
    ]
    assert [job_kind(name) for name in names] == [
        "planner",
        "extractor",
        "executor",
        "select",
        "replay",
        "export",
        "executions",
    ]
