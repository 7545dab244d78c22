"""Exactly-once effects against real worker processes: a worker paused mid-extraction (SIGSTOP: what an overloaded
machine does to a process, for longer than its heartbeat lease) loses its job to a second worker, which retries it
and the plan succeeds; resumed, the paused worker's attempt is stale and changes nothing, neither the record nor a
file of the finished plan."""

import hashlib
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
from tests.test_faults import wait_for_progress
from tests.test_plans_e2e import submit, wait


def worker_running(redis: Redis, queue_name: str, job_id: str, timeout_s: float = 60) -> Worker:
    deadline = time.monotonic() + timeout_s
    while True:
        for worker in Worker.all(queue=queue(queue_name, redis)):
            if worker.get_current_job_id() == job_id:
                return worker
        assert time.monotonic() < deadline, f"no worker runs {job_id}"
        time.sleep(0.02)


def wait_idle(redis: Redis, queue_name: str, pid: int, timeout_s: float = 120) -> None:
    deadline = time.monotonic() + timeout_s
    while not any(w.pid == pid and w.get_state() == "idle" for w in Worker.all(queue=queue(queue_name, redis))):
        assert time.monotonic() < deadline, f"worker {pid} did not finish its job"
        time.sleep(0.1)


def snapshot(folder: Path) -> dict[str, tuple[int, str]]:
    return {
        str(p.relative_to(folder)): (p.stat().st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest())
        for p in folder.rglob("*")
        if p.is_file()
    }


def test_a_stale_attempt_changes_nothing_after_a_newer_one_finished_the_plan(
    settings: Settings, tmp_path: Path
) -> None:
    env = {**settings_env(settings), "LVP_HEARTBEAT_TTL_S": "3", "LVP_JOB_RETRIES": "2"}
    services = {name: SERVICES[name] for name in ("gateway", "planner", "extractor")}  # robot none: no executor
    with Stack(env=env, port=free_port(), services=services) as stack:
        second = subprocess.Popen([sys.executable, "-m", SERVICES["extractor"]], env=stack.env)
        try:
            redis = Redis.from_url(stack.env["LVP_REDIS_URL"])
            client = httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=30)
            while Worker.count(queue=queue("extractor", redis)) < 2:
                time.sleep(0.1)
            plan = submit(client, ["pick up the cup"], robot="none")
            wait_for_progress(client, plan["id"], "extractor", at_least=0.1)
            paused = worker_running(redis, "extractor", f"{plan['id']}-extractor")
            os.kill(paused.pid, signal.SIGSTOP)
            try:
                done = wait(client, plan["id"], timeout_s=120)
                assert done["status"] == "succeeded", done
                assert done["extraction"]["attempts"] == 2, done["extraction"]
                record = redis.hgetall(f"lvp:plan:{plan['id']}")
                files = snapshot(Path(settings.store) / plan["id"])
            finally:
                os.kill(paused.pid, signal.SIGCONT)
            wait_idle(redis, "extractor", paused.pid)
            assert redis.hgetall(f"lvp:plan:{plan['id']}") == record
            assert snapshot(Path(settings.store) / plan["id"]) == files
        finally:
            second.kill()
            second.wait()
