"""`table_height` on a plan reaches the executor's collision checks (commands.json says it came from the request);
a value that is not a number is refused at submission."""

import httpx
import pytest

from cli.stack import Stack
from tests.conftest import API_KEY
from tests.images import scene
from tests.test_plans_e2e import submit, wait


@pytest.fixture
def client(stack: Stack) -> httpx.Client:
    return httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=60)


def test_a_plans_table_height_is_the_one_its_commands_are_checked_against(client: httpx.Client) -> None:
    queued = submit(client, ["pick up the cup"], seed="3", robot="franka_panda", table_height="-0.03")
    assert queued["options"]["table_height"] == -0.03
    plan = wait(client, queued["id"], timeout_s=240)
    commands = client.get(plan["links"]["commands"]).json()
    assert commands["collisions"]["table_height"] == -0.03
    assert commands["collisions"]["table_height_source"] == "request"


@pytest.mark.parametrize("value", ["x", "true", "nan"])
def test_a_table_height_that_is_not_a_number_is_refused(client: httpx.Client, value: str) -> None:
    parts = [("image", ("scene.jpg", scene(), "image/jpeg")), ("instruction", (None, "pick up the cup"))]
    response = client.post("/v1/plans", files=[*parts, ("table_height", (None, value))])
    assert response.status_code == 422, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    assert "table_height" in response.text
