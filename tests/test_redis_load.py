"""Redis load per plan, counted: the commands the whole stack (gateway and the three workers, as processes) sends to
a Redis of its own while a stub plan with a robot runs (one stage, then two), less what the idle stack sends in the
same time (workers' heartbeats and dequeue polls), from INFO commandstats; the client polls the plan's status once a
second meanwhile. The README's capacity section quotes the printed figures (`pytest -s tests/test_redis_load.py`)."""

import time
from pathlib import Path
from typing import NamedTuple

import httpx
from redis import Redis

from cli.stack import Stack, free_port
from tests.conftest import API_KEY
from tests.test_plans_e2e import submit

IDLE_WINDOW_S = 10.0
POLL_INTERVAL_S = 1.0
POLLS_MEASURED = 10
STACK_START_TIMEOUT_S = 300  # four Python processes importing at once on a loaded 2-core machine
MAX_COMMANDS_PER_PLAN = 5000
"""Well above what a plan needs today (see the README), low enough that a job polling Redis in a loop fails it."""


def command_counts(redis: Redis) -> dict[str, int]:
    stats: dict[str, dict[str, int]] = redis.info("commandstats")
    return {name.removeprefix("cmdstat_"): int(fields["calls"]) for name, fields in stats.items()}


def difference(after: dict[str, int], before: dict[str, int]) -> dict[str, int]:
    return {name: calls - before.get(name, 0) for name, calls in after.items() if calls > before.get(name, 0)}


class Run(NamedTuple):
    commands: dict[str, int]
    duration_s: float
    polls: int
    plan_id: str


def run_plan(client: httpx.Client, redis: Redis, stages: int) -> Run:
    """Commands sent while one plan of `stages` stages with a robot runs, its duration, and the status polls."""
    before, t0 = command_counts(redis), time.monotonic()
    plan = submit(client, ["pick up the cup", "put it in the bowl"][:stages], robot="franka_panda", seed="3")
    polls = 0
    while (plan := client.get(f"/v1/plans/{plan['id']}").json())["status"] not in ("succeeded", "failed"):
        polls += 1
        assert time.monotonic() - t0 < 300, plan
        time.sleep(POLL_INTERVAL_S)
    assert plan["status"] == "succeeded", plan
    return Run(difference(command_counts(redis), before), time.monotonic() - t0, polls, plan["id"])


def test_redis_commands_per_plan(tmp_path: Path) -> None:
    # An embedded Redis of the stack's own (LVP_REDIS_URL empty): no other test's or developer's commands in it.
    env = {"LVP_REDIS_URL": "", "LVP_STORE": str(tmp_path / "store"), "LVP_API_KEYS": API_KEY}
    stack = Stack(env=env, port=free_port(), data=tmp_path).start(timeout_s=STACK_START_TIMEOUT_S)
    try:
        with Redis.from_url(stack.env["LVP_REDIS_URL"]) as redis:
            client = httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=30)
            time.sleep(2)  # workers past their start-up registration
            idle_start, t0 = command_counts(redis), time.monotonic()
            time.sleep(IDLE_WINDOW_S)
            idle_rate = sum(difference(command_counts(redis), idle_start).values()) / (time.monotonic() - t0)
            runs = {stages: run_plan(client, redis, stages) for stages in (1, 2)}
            # What one status poll costs, a second apart as above, on the finished plan (its record then changes no
            # more, so this is the cheapest case: a running plan's record is read again after each of its writes).
            plan_id = runs[2].plan_id
            before, t1 = command_counts(redis), time.monotonic()
            for _ in range(POLLS_MEASURED):
                client.get(f"/v1/plans/{plan_id}").raise_for_status()
                time.sleep(POLL_INTERVAL_S)
            polling = sum(difference(command_counts(redis), before).values()) - idle_rate * (time.monotonic() - t1)
            poll_cost = polling / POLLS_MEASURED
    finally:
        stack.stop()

    print(f"\nredis commands, idle stack (3 workers, gateway): {idle_rate:.1f}/s; a status poll: {poll_cost:.1f}")
    per_plan, unpolled = {}, {}
    for stages, (during, duration, polls, _) in runs.items():
        total = sum(during.values())
        per_plan[stages] = total - idle_rate * duration
        unpolled[stages] = per_plan[stages] - polls * poll_cost
        top = ", ".join(f"{name} {calls}" for name, calls in sorted(during.items(), key=lambda kv: -kv[1])[:8])
        print(
            f"{stages}-stage plan: {total} during it ({duration:.1f} s, {polls} status polls), "
            f"{per_plan[stages]:.0f} less the idle rate, {unpolled[stages]:.0f} less the polls too; most called: {top}"
        )
    print(f"each further stage: {per_plan[2] - per_plan[1]:.0f}, {unpolled[2] - unpolled[1]:.0f} less the polls")
    assert 0 < per_plan[1] < per_plan[2] < MAX_COMMANDS_PER_PLAN, (per_plan, runs)
