"""An executor that raises on a request answers a problem of its own kind (422), not 503 "overloaded": retrying
the same request would fail the same way. Against the stack's real executor worker."""

import httpx

from cli.stack import Stack
from tests.conftest import API_KEY
from tests.test_executions_e2e import reachable_trajectory


def test_an_executor_failure_is_a_422_execution_failed_problem(stack: Stack) -> None:
    trajectory, _ = reachable_trajectory("franka_panda")
    # A rotation, so it passes validation, but a translation whose square overflows inside the executor.
    calibration = {"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "translation": [1e300, 0, 0]}
    response = httpx.post(
        f"{stack.url}/v1/executions",
        headers={"Authorization": f"Bearer {API_KEY}"},
        timeout=60,
        json={"trajectory": trajectory, "robot": "franka_panda", "calibration": calibration},
    )
    assert response.status_code == 422, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    problem = response.json()
    assert problem["type"] == "/problems/execution-failed" and "OverflowError" in problem["detail"]
    assert "Traceback" not in response.text
