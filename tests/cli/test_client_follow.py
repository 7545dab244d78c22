"""`Client.follow`, which `lvp plan --wait` uses: a plan's status events to the end, across a gateway restart."""

import pytest
from redis import Redis

from cli.client import ApiError, Client
from shared.records import PlanRecords
from shared.settings import Settings
from tests.conftest import API_KEY, Gateway
from tests.gateway.test_plan_chain import submit


def test_follow_goes_on_across_a_gateway_restart(settings: Settings, redis: Redis) -> None:
    with Gateway(settings) as first:
        client = Client(first.url, API_KEY)
        plan = submit(client.http, 1).json()
        statuses = client.follow(plan["id"])
        assert next(statuses)["status"] == "queued"
    PlanRecords(redis).set_state(plan["id"], "canceled", "queued")  # while no gateway is up
    with Gateway(settings, port=first.port):
        assert [p["status"] for p in statuses] == ["canceled"]


def test_follow_raises_the_problem_of_an_unknown_plan(gateway: Gateway) -> None:
    with pytest.raises(ApiError) as error:
        next(Client(gateway.url, API_KEY).follow("pl_00000000000000000000000000"))
    assert error.value.status == 404
