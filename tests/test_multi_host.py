"""Workers on several hosts, sharing only Redis and S3 over a network: each service in its own network namespace.

Hosts: `store` (redis-server and radosgw, from scripts/s3_test_server.sh, both on the host's address), `gateway`,
`planner-a` and `planner-b` (a planner worker each), `extractor`, `executor`, and `client` (the test's own requests).
Every process has its own working folder and LVP_STORE=s3://..., so nothing but the network joins them. A plan
succeeds while the planner worker running its first stage is SIGKILLed mid-stage: the other host's worker retries
the stage once the killed one's heartbeat lapses, and every object the manifest lists is in S3 with its sha256.
"""

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import boto3
import httpx
import pytest
from redis import Redis
from rq import Worker

from shared.queue import queue
from tests.conftest import API_KEY
from tests.netns import Host, HostThread, Network, netns_unavailable
from tests.test_faults import job_state
from tests.test_plans_e2e import submit

REPO = Path(__file__).resolve().parents[1]
S3_SCRIPT = REPO / "scripts" / "s3_test_server.sh"
REDIS_PORT = 6379
S3_PORT = 7480
BUCKET = "lvp-multi-host"
ACCESS_KEY = "multihostaccess"
SECRET_KEY = "multihostsecret0123456789"
PREFIX = "artifacts"
WORKERS = {
    "planner-a": "services.planner.worker",
    "planner-b": "services.planner.worker",
    "extractor": "services.extractor.worker",
    "executor": "services.executor.worker",
}


def unavailable() -> str | None:
    if reason := netns_unavailable():
        return reason
    if shutil.which("redis-server") is None:
        return "redis-server is not installed"
    if shutil.which("radosgw") is None and os.geteuid() != 0:
        return "radosgw is not installed (scripts/s3_test_server.sh installs it as root)"
    return None


@dataclass
class Cluster:
    network: Network
    client: HostThread
    processes: dict[str, subprocess.Popen]
    s3_env: dict[str, str]
    hosts: dict[str, Host]
    logs: Path

    def http(self, fn: Callable[[httpx.Client], Any]) -> Any:
        """fn(client) on the client host, with a client for the gateway."""
        url = f"http://{self.hosts['gateway'].address}:8000"

        def call() -> Any:
            with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=30) as client:
                return fn(client)

        return self.client.call(call)

    def redis(self, fn: Callable[[Redis], Any]) -> Any:
        def call() -> Any:
            with Redis(host=self.hosts["store"].address, port=REDIS_PORT) as redis:
                return fn(redis)

        return self.client.call(call)

    def s3(self, fn: Callable[[Any], Any]) -> Any:
        def call() -> Any:
            return fn(
                boto3.client(
                    "s3",
                    endpoint_url=self.s3_env["LVP_TEST_S3_ENDPOINT"],
                    aws_access_key_id=self.s3_env["LVP_TEST_S3_ACCESS_KEY"],
                    aws_secret_access_key=self.s3_env["LVP_TEST_S3_SECRET_KEY"],
                    region_name=self.s3_env["LVP_TEST_S3_REGION"],
                )
            )

        return self.client.call(call)

    def log_tails(self) -> str:
        return "\n".join(
            f"--- {log.name}\n{log.read_text(errors='replace')[-3000:]}" for log in self.logs.glob("*.log")
        )


def service_env(s3: dict[str, str], store: Host, **extra: str) -> dict[str, str]:
    """The machine's environment without any LVP_ or AWS_ setting of the test run, then the cluster's."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("LVP_", "AWS_"))}
    env.update(
        PYTHONPATH=str(REPO),
        LVP_REDIS_URL=f"redis://{store.address}:{REDIS_PORT}/0",
        LVP_STORE=f"s3://{BUCKET}/{PREFIX}",
        LVP_S3_ENDPOINT_URL=s3["LVP_TEST_S3_ENDPOINT"],
        AWS_ACCESS_KEY_ID=s3["LVP_TEST_S3_ACCESS_KEY"],
        AWS_SECRET_ACCESS_KEY=s3["LVP_TEST_S3_SECRET_KEY"],
        AWS_DEFAULT_REGION=s3["LVP_TEST_S3_REGION"],
        LVP_API_KEYS=API_KEY,
        LVP_HEARTBEAT_TTL_S="3",
        LVP_JOB_RETRIES="2",
        **extra,
    )
    return env


def parse_env(text: str) -> dict[str, str]:
    pairs = (line.removeprefix("export ").split("=", 1) for line in text.splitlines() if line.startswith("export "))
    return {key: value for key, value in pairs}


def wait_until(what: str, check: Callable[[], bool], timeout_s: float, cluster: Cluster | None = None) -> None:
    deadline = time.monotonic() + timeout_s
    while not check():
        if cluster is not None:
            for name, process in cluster.processes.items():
                assert process.poll() is None or name.startswith("killed-"), (
                    f"{name} exited with {process.returncode}\n{cluster.log_tails()}"
                )
        assert time.monotonic() < deadline, f"{what} not within {timeout_s} s" + (
            f"\n{cluster.log_tails()}" if cluster else ""
        )
        time.sleep(0.1)


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[Cluster]:
    if reason := unavailable():
        if os.environ.get("LVP_REQUIRE_S3"):
            pytest.fail(f"the multi-host test must run here (LVP_REQUIRE_S3 is set): {reason}")
        pytest.skip(reason)
    network = Network(f"lvp{os.getpid()}")
    processes: dict[str, subprocess.Popen] = {}
    logs = tmp_path / "logs"
    logs.mkdir()
    s3_dir = tmp_path / "s3"
    store: Host | None = None
    s3_server: subprocess.Popen | None = None
    try:
        hosts = {name: network.add_host(name) for name in ("store", "gateway", *WORKERS, "client")}
        store = hosts["store"]
        processes["redis"] = network.spawn(
            store,
            [
                "redis-server",
                "--bind",
                store.address,
                "--port",
                str(REDIS_PORT),
                "--save",
                "",
                "--appendonly",
                "no",
                "--protected-mode",
                "no",
            ],
            dict(os.environ),
            logs / "redis.log",
            tmp_path / "store",
        )
        # radosgw starts (~20 s) while the services import: they reach S3 only once a job or a request needs it.
        s3 = {
            "LVP_TEST_S3_ENDPOINT": f"http://{store.address}:{S3_PORT}",
            "LVP_TEST_S3_ACCESS_KEY": ACCESS_KEY,
            "LVP_TEST_S3_SECRET_KEY": SECRET_KEY,
            "LVP_TEST_S3_REGION": "us-east-1",
        }
        s3_server = subprocess.Popen(
            network.command(store, ["bash", str(S3_SCRIPT), "start"]),
            env={
                **os.environ,
                "S3_TEST_DIR": str(s3_dir),
                "S3_TEST_HOST": store.address,
                "S3_TEST_PORT": str(S3_PORT),
                "S3_TEST_BUCKET": BUCKET,
                "S3_TEST_ACCESS_KEY": ACCESS_KEY,
                "S3_TEST_SECRET_KEY": SECRET_KEY,
            },
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        client = network.thread_on(hosts["client"])
        cluster = Cluster(network, client, processes, s3, hosts, logs)
        processes["gateway"] = network.spawn(
            hosts["gateway"],
            [sys.executable, "-m", "services.gateway"],
            service_env(s3, store, LVP_HOST=hosts["gateway"].address, LVP_PORT="8000"),
            logs / "gateway.log",
            tmp_path / "gateway",
        )
        for name, module in WORKERS.items():
            processes[name] = network.spawn(
                hosts[name],
                [sys.executable, "-m", module],
                service_env(s3, store),
                logs / f"{name}.log",
                tmp_path / name,
            )

        out, err = s3_server.communicate(timeout=300)
        assert s3_server.returncode == 0, err
        assert parse_env(out)["LVP_TEST_S3_ENDPOINT"] == s3["LVP_TEST_S3_ENDPOINT"]

        def ready() -> bool:
            try:
                if cluster.http(lambda c: c.get("/readyz").status_code) != 200:
                    return False
            except httpx.TransportError:
                return False
            return cluster.redis(lambda r: Worker.count(queue=queue("planner", r))) == 2

        wait_until("the cluster", ready, 120, cluster)
        yield cluster
    finally:
        if s3_server is not None and s3_server.poll() is None:
            s3_server.kill()
        for process in processes.values():
            if process.poll() is None:
                process.kill()
            process.wait()
        if store is not None and s3_dir.exists():
            subprocess.run(
                network.command(store, ["bash", str(S3_SCRIPT), "stop"]),
                env={**os.environ, "S3_TEST_DIR": str(s3_dir)},
                capture_output=True,
                timeout=120,
            )
        network.close()


def busy_planner(cluster: Cluster, job_id: str) -> str:
    """The host whose planner worker runs the job."""

    def pid(redis: Redis) -> int | None:
        for worker in Worker.all(queue=queue("planner", redis)):
            if worker.get_current_job_id() == job_id:
                return worker.pid
        return None

    running = cluster.redis(pid)
    names = [name for name in ("planner-a", "planner-b") if cluster.processes[name].pid == running]
    assert names, f"no planner worker runs {job_id} (pid {running})"
    return names[0]


def test_plan_on_several_hosts_survives_a_planner_host_dying_mid_stage(cluster: Cluster) -> None:
    plan = cluster.http(lambda c: submit(c, ["pick up the cup"], robot="franka_panda", seed="5"))
    plan_id = plan["id"]

    def stage_running(at_least: float) -> Callable[[], bool]:
        def check() -> bool:
            state = job_state(cluster.http(lambda c: c.get(f"/v1/plans/{plan_id}").json()), "planner-1")
            assert state["status"] in ("queued", "running"), state
            return state["status"] == "running" and state["progress"] >= at_least

        return check

    wait_until("planner-1 at 20%", stage_running(0.2), 120, cluster)
    job_id = f"{plan_id}-planner-1"  # shared.queue.rq_job_id
    victim = busy_planner(cluster, job_id)
    killed = cluster.processes.pop(victim)
    killed.send_signal(signal.SIGKILL)
    killed.wait()
    cluster.processes[f"killed-{victim}"] = killed

    def done() -> bool:
        status = cluster.http(lambda c: c.get(f"/v1/plans/{plan_id}").json())["status"]
        return status in ("succeeded", "failed", "canceled")

    wait_until("the plan's end", done, 180, cluster)
    plan = cluster.http(lambda c: c.get(f"/v1/plans/{plan_id}").json())
    assert plan["status"] == "succeeded", f"{plan}\n{cluster.log_tails()}"
    assert job_state(plan, "planner-1")["attempts"] == 2
    assert plan["execution"]["status"] == "succeeded"

    # Every artifact the manifest lists is an object in the bucket with the manifest's size and sha256.
    def objects(s3: Any) -> tuple[dict, dict[str, bytes]]:
        listed = s3.list_objects_v2(Bucket=BUCKET, Prefix=f"{PREFIX}/{plan_id}/")
        keys = [item["Key"] for item in listed.get("Contents", [])]
        data = {key: s3.get_object(Bucket=BUCKET, Key=key)["Body"].read() for key in keys}
        return json.loads(data[f"{PREFIX}/{plan_id}/manifest.json"]), data

    manifest, data = cluster.s3(objects)
    names = {entry["name"] for entry in manifest["artifacts"]}
    assert {"video.mp4", "trajectory.json", "commands.json", "replay.mp4", "stages/1/video.mp4"} <= names
    for entry in manifest["artifacts"]:
        body = data[f"{PREFIX}/{plan_id}/{entry['name']}"]
        assert (len(body), hashlib.sha256(body).hexdigest()) == (entry["size"], entry["sha256"]), entry["name"]
    # ... and the gateway serves those same bytes.
    video = cluster.http(lambda c: c.get(f"/v1/plans/{plan_id}/video").content)
    assert video == data[f"{PREFIX}/{plan_id}/video.mp4"]
