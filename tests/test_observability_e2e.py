"""Logs and metrics of a real stack (gateway, planner and extractor processes, JSON logs to files, the workers'
metrics ports): a request's id appears in the gateway's line and in every job's lines for its plan; the gateway's
/metrics and the workers' move after a plan; no MediaPipe start-up noise and no traceback in any output."""

import json
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from cli.stack import Stack, free_port
from tests.conftest import API_KEY
from tests.gateway.test_admission import AUTH
from tests.gateway.test_metrics import scrape, value
from tests.images import scene

SERVICES = {
    "gateway": "services.gateway",
    "planner": "services.planner.worker",
    "extractor": "services.extractor.worker",
}
REQUEST_ID = "e2e-trace.7"


def free_ports(n: int) -> int:
    """A port P with P .. P + n - 1 free now."""
    while True:
        base = free_port()
        if all(_free(port) for port in range(base, base + n)):
            return base


def _free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


@pytest.fixture(scope="module")
def observed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Stack, Path, int]]:
    """A stack of its own, on an embedded Redis (LVP_REDIS_URL empty), so no other test's database is touched."""
    folder = tmp_path_factory.mktemp("observed")
    metrics_port = free_ports(2)
    env = {
        "LVP_REDIS_URL": "",
        "LVP_STORE": str(folder / "store"),
        "LVP_API_KEYS": API_KEY,
        "LVP_LOG_FORMAT": "json",
        "LVP_METRICS_PORT": str(metrics_port),
    }
    logs = folder / "logs"
    with Stack(env=env, port=free_port(), data=folder, services=SERVICES, logs=logs) as stack:
        yield stack, logs, metrics_port


def lines(logs: Path, name: str) -> list[dict[str, object]]:
    return [json.loads(line) for line in (logs / f"{name}.log").read_text().splitlines() if line.startswith("{")]


def test_a_request_id_follows_its_plan_through_the_logs_and_metrics_move(observed: tuple[Stack, Path, int]) -> None:
    stack, logs, metrics_port = observed
    before = scrape(stack.url)
    parts = [("image", ("a.jpg", scene(), "image/jpeg")), ("instruction", (None, "pick up the cup"))]
    parts.append(("robot", (None, "none")))
    answer = httpx.post(f"{stack.url}/v1/plans", files=parts, headers=AUTH | {"X-Request-ID": REQUEST_ID}, timeout=60)
    assert answer.status_code == 202, answer.text
    plan_id = answer.json()["id"]
    deadline = time.monotonic() + 240
    while (status := httpx.get(f"{stack.url}/v1/plans/{plan_id}", headers=AUTH).json()["status"]) not in (
        "succeeded",
        "failed",
    ):
        assert time.monotonic() < deadline, "the plan did not finish"
        time.sleep(0.5)
    assert status == "succeeded"
    time.sleep(0.5)  # the jobs' last lines are written after their record

    [accepted] = [x for x in lines(logs, "gateway") if x.get("request_id") == REQUEST_ID]
    assert accepted["msg"] == "request" and accepted["route"] == "/v1/plans" and accepted["status"] == 202
    for worker, job in (("planner", "planner-1"), ("extractor", "extractor")):
        mine = [x for x in lines(logs, worker) if x.get("plan_id") == plan_id]
        assert [x["msg"] for x in mine] == ["job started", "job ended"], mine
        assert all(x["request_id"] == REQUEST_ID and x["job"] == job and x["attempt"] == 1 for x in mine)
        assert mine[1]["outcome"] == "succeeded" and float(mine[1]["duration_s"]) > 0  # type: ignore[arg-type]
        assert mine[0]["worker"] and mine[0]["worker"] == mine[1]["worker"]

    after = scrape(stack.url)
    assert value(after, "lvp_http_requests_total", method="POST", route="/v1/plans", status="202") == 1 + value(
        before, "lvp_http_requests_total", method="POST", route="/v1/plans", status="202"
    )
    assert value(after, "lvp_plans", kind="plan", status="succeeded") == 1
    assert value(after, "lvp_workers", queue="planner") == value(after, "lvp_workers", queue="extractor") == 1
    planner, extractor = scrape(f"http://127.0.0.1:{metrics_port}"), scrape(f"http://127.0.0.1:{metrics_port + 1}")
    assert value(planner, "lvp_job_duration_seconds_count", queue="planner", kind="planner", outcome="succeeded") == 1
    assert value(planner, "lvp_planner_step_seconds_count") >= 10
    assert (
        value(extractor, "lvp_job_duration_seconds_count", queue="extractor", kind="extractor", outcome="succeeded")
        == 1
    )
    assert value(extractor, "lvp_extraction_frames_per_second_count") == 1
    assert value(extractor, "lvp_extraction_frames_per_second_sum") > 0

    for name in SERVICES:
        output = (logs / f"{name}.log").read_text()
        assert "Traceback" not in output and "INFO: " not in output and "WARNING: " not in output, output[:2000]
