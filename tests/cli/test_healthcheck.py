"""`lvp healthcheck` (docker-compose's health checks) against the running stack: the gateway is ready and each
queue's worker on this host heartbeats; a gateway that does not answer, a Redis without workers and an unreachable
Redis are unhealthy, each with one line saying why."""

import os
import subprocess
import sys
from urllib.parse import urlsplit

import pytest

from cli.stack import Stack, free_port
from shared.queue import QUEUES

CHECK = [sys.executable, "-m", "cli.healthcheck"]


def check(*args: str, **env: str) -> subprocess.CompletedProcess:
    result = subprocess.run([*CHECK, *args], env={**os.environ, **env}, capture_output=True, text=True, timeout=60)
    assert "Traceback" not in result.stderr, result.stderr
    return result


def stack_env(stack: Stack) -> dict[str, str]:
    return {"LVP_REDIS_URL": stack.env["LVP_REDIS_URL"], "LVP_HOST": "127.0.0.1", "LVP_PORT": str(stack.port)}


def test_the_running_stack_is_healthy(stack: Stack) -> None:
    assert check("gateway", **stack_env(stack)).returncode == 0
    for name in QUEUES:
        result = check("worker", name, **stack_env(stack))
        assert result.returncode == 0, (name, result.stderr)


def test_a_gateway_that_does_not_answer_is_unhealthy(stack: Stack) -> None:
    port = str(free_port())
    result = check("gateway", **{**stack_env(stack), "LVP_PORT": port, "LVP_HOST": "0.0.0.0"})
    assert result.returncode == 1 and f"http://127.0.0.1:{port}/readyz" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("queue_name", QUEUES)
def test_a_redis_without_this_queues_worker_is_unhealthy(queue_name: str, redis_url: str, stack: Stack) -> None:
    # The suite's own database: the stack's workers are registered in the next one.
    assert redis_url != stack.env["LVP_REDIS_URL"]
    result = check("worker", queue_name, LVP_REDIS_URL=redis_url)
    assert result.returncode == 1 and f"no worker of queue {queue_name!r}" in result.stderr, result.stderr


def test_an_unreachable_redis_is_unhealthy(stack: Stack) -> None:
    parts = urlsplit(stack.env["LVP_REDIS_URL"])
    url = f"redis://127.0.0.1:{free_port()}/0" if parts.scheme != "unix" else "unix:///nonexistent/redis.sock"
    result = check("worker", "planner", LVP_REDIS_URL=url)
    assert result.returncode == 1 and "Redis unreachable" in result.stderr, result.stderr
