"""The local stack is supervised: `lvp serve` restarts a SIGKILLed worker and keeps serving, the embedded Redis
keeps an append-only file and is restarted too, and only a crash loop stops the stack."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
from redis import Redis
from rq import Worker

from cli.stack import SERVICES, Stack, free_port
from shared.queue import queue
from shared.settings import Settings
from tests.conftest import API_KEY, settings_env
from tests.test_faults import check_manifest, wait_for_progress
from tests.test_plans_e2e import submit, wait


def wait_ready(url: str, process: subprocess.Popen, timeout_s: float = 120) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        assert process.poll() is None, f"lvp serve exited with code {process.returncode}"
        try:
            if httpx.get(f"{url}/readyz", timeout=2).status_code == 200:
                return
        except httpx.TransportError:
            pass
        assert time.monotonic() < deadline, "lvp serve was not ready"
        time.sleep(0.2)


def worker_pids(redis: Redis, name: str) -> set[int]:
    return {w.pid for w in Worker.all(queue=queue(name, redis))}


def test_lvp_serve_restarts_a_killed_worker_and_its_plan_succeeds(settings: Settings, tmp_path: Path) -> None:
    port, log = free_port(), tmp_path / "serve.log"
    env = {**os.environ, **settings_env(settings), "LVP_HEARTBEAT_TTL_S": "3", "LVP_JOB_RETRIES": "2"}
    with open(log, "w") as out:
        # A session of its own, so that a failed test can stop the services with it (they would outlive a SIGKILL).
        serve = subprocess.Popen(
            [sys.executable, "-m", "cli.main", "serve", "--port", str(port)],
            env=env,
            stderr=out,
            start_new_session=True,
        )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_ready(url, serve)
        redis = Redis.from_url(settings.redis_url or "")
        client = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=30)
        plan = submit(client, ["pick up the cup"], robot="none")
        wait_for_progress(client, plan["id"], "extractor", at_least=0.1)
        (killed,) = worker_pids(redis, "extractor")
        os.kill(killed, signal.SIGKILL)
        done = wait(client, plan["id"], timeout_s=120)
        assert done["status"] == "succeeded" and done["extraction"]["attempts"] == 2, done
        check_manifest(client, done)
        assert serve.poll() is None, "the stack stopped"
        assert len(worker_pids(redis, "extractor") - {killed}) == 1
        assert "extractor exited with code -9; restarting it in" in log.read_text()
        serve.send_signal(signal.SIGINT)
        assert serve.wait(30) == 0
    finally:
        if serve.poll() is None:
            os.killpg(serve.pid, signal.SIGKILL)
            serve.wait()


def test_an_accepted_plan_survives_a_sigkill_of_the_embedded_redis(settings: Settings, tmp_path: Path) -> None:
    env = {**settings_env(settings), "LVP_REDIS_URL": ""}  # unset: the stack embeds its own Redis
    services = {name: SERVICES[name] for name in ("gateway", "planner", "extractor")}  # robot none: no executor
    with Stack(env=env, port=free_port(), services=services) as stack:
        assert stack.redis is not None and stack.redis.folder == tmp_path / "redis"
        client = httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=30)
        plan = wait(client, submit(client, ["pick up the cup"], robot="none")["id"])
        assert plan["status"] == "succeeded", plan
        time.sleep(1.5)  # appendfsync everysec: what Redis acknowledged more than a second ago is on disk
        killed = stack.redis.process
        killed.send_signal(signal.SIGKILL)
        killed.wait()
        deadline = time.monotonic() + 30
        while (response := client.get(f"/v1/plans/{plan['id']}")).status_code == 503:
            assert time.monotonic() < deadline, "Redis was not restarted"
            time.sleep(0.2)
        assert stack.redis.process is not killed and stack.redis.process.poll() is None
        assert response.status_code == 200 and response.json()["status"] == "succeeded", response.text
        check_manifest(client, response.json())
        after = wait(client, submit(client, ["put it down"], robot="none")["id"])
        assert after["status"] == "succeeded", after


def test_a_crash_loop_stops_supervision(settings: Settings) -> None:
    stack = Stack(env=settings_env(settings), port=free_port(), services={"gateway": SERVICES["gateway"]})
    stack.restart_backoff_s = 0.05
    with stack:
        stack.services["gateway"] = "lvp_no_such_module"  # every restart exits at once
        stack.processes["gateway"].send_signal(signal.SIGKILL)
        deadline = time.monotonic() + 30
        while stack.failure is None:
            assert time.monotonic() < deadline, "no crash loop detected"
            time.sleep(0.1)
        assert stack.failure.startswith("gateway exited with code 1 after 5 restarts"), stack.failure
