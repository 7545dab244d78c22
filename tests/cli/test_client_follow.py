"""`Client.follow`, which `lvp plan --wait` uses: a plan's status events to the end, across a gateway restart and
a gateway that answers 503 while Redis is down."""

import threading
import time
from pathlib import Path

import pytest
from redis import Redis

from cli.client import ApiError, Client
from shared.records import PlanRecords
from shared.settings import Settings
from tests.conftest import API_KEY, Gateway
from tests.gateway.test_plan_chain import submit
from tests.test_faults import AofRedis


def test_follow_goes_on_across_a_gateway_restart(settings: Settings, redis: Redis) -> None:
    with Gateway(settings) as first:
        client = Client(first.url, API_KEY)
        plan = submit(client.http, 1).json()
        statuses = client.follow(plan["id"])
        assert next(statuses)["status"] == "queued"
    PlanRecords(redis).set_state(plan["id"], "canceled", "queued")  # while no gateway is up
    with Gateway(settings, port=first.port):
        assert [p["status"] for p in statuses] == ["canceled"]


def test_follow_waits_out_a_gateway_without_redis(settings: Settings, tmp_path: Path) -> None:
    redis_server = AofRedis(tmp_path / "aof")
    redis_server.start()
    settings = settings.model_copy(update={"redis_url": redis_server.url})
    plan: dict = {}

    def redis_back_and_plan_canceled() -> None:
        time.sleep(5)  # meanwhile every reconnect is answered 503
        redis_server.start()
        PlanRecords(Redis.from_url(redis_server.url)).set_state(plan["id"], "canceled", "queued")

    writer = threading.Thread(target=redis_back_and_plan_canceled)
    try:
        with Gateway(settings) as first:
            client = Client(first.url, API_KEY)
            plan.update(submit(client.http, 1).json())
            statuses = client.follow(plan["id"])
            assert next(statuses)["status"] == "queued"
            redis_server.stop()
        with Gateway(settings, port=first.port, wait_for_updates=False):
            writer.start()
            assert [p["status"] for p in statuses] == ["canceled"]
    finally:
        if writer.is_alive():
            writer.join()
        redis_server.stop()


def test_follow_raises_the_problem_of_an_unknown_plan(gateway: Gateway) -> None:
    with pytest.raises(ApiError) as error:
        next(Client(gateway.url, API_KEY).follow("pl_00000000000000000000000000"))
    assert error.value.status == 404
