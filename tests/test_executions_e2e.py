"""Executions through the gateway and an executor worker process: synchronous commands, and bad input as 4xx."""

import json

import httpx
import numpy as np
import pytest

from cli.stack import Stack
from services.executor.model import load_robot
from shared.schemas.common import Calibration
from tests.conftest import API_KEY
from tests.executor.fk_trajectories import joint_path, trajectory_from_poses, wrist_poses_c0


@pytest.fixture
def client(stack: Stack) -> httpx.Client:
    return httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=60)


def reachable_trajectory(robot_name: str) -> tuple[dict, Calibration]:
    robot = load_robot(robot_name)
    calibration = Calibration(rotation=np.eye(3).tolist(), translation=[0.0, 0.0, 0.0])
    q = joint_path(robot, np.random.default_rng(3), frames=49)
    trajectory = trajectory_from_poses(wrist_poses_c0(robot, q, calibration))
    return json.loads(trajectory.model_dump_json(by_alias=True)), calibration


def test_execution_answers_commands_synchronously(client: httpx.Client) -> None:
    trajectory, calibration = reachable_trajectory("franka_panda")
    response = client.post(
        "/v1/executions",
        json={"trajectory": trajectory, "robot": "franka_panda", "calibration": calibration.model_dump()},
    )
    assert response.status_code == 200, response.text
    commands = response.json()
    assert commands["schema"] == "lvp.robot_commands/v1" and commands["robot"] == "franka_panda"
    assert commands["control_hz"] == 15 and len(commands["joint_names"]) == 7
    times = [p["time_from_start"] for p in commands["points"]]
    assert all(b > a for a, b in zip(times, times[1:]))


@pytest.mark.parametrize(
    "mutate,status,detail",
    [
        (lambda body: body.update(robot="r2d2"), 422, "body.robot: "),
        (
            lambda body: body["trajectory"]["frames"][3]["wrist"].update(quaternion_wxyz=[1, 1, 0, 0]),
            422,
            "body.trajectory.frames.3.wrist: Value error, quaternion_wxyz must have unit norm",
        ),
        (lambda body: body["trajectory"]["frames"][4].update(t=0.0), 422, "strictly increasing"),
        (lambda body: body["trajectory"].update(schema="lvp.something_else/v1"), 422, "body.trajectory.schema: "),
        (lambda body: body["trajectory"].update(fps=0), 422, "body.trajectory.fps: Input should be greater than 0"),
        (lambda body: body.update(table_height=750), 422, "body.table_height: Value error, must be within 2 m"),
        (lambda body: body.update(calibration={"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]}), 422, "rotation"),
        (lambda body: body.update(initial_q=[0.0, 0.1]), 422, "initial_q"),
    ],
)
def test_bad_execution_requests_are_4xx_problems(client: httpx.Client, mutate, status: int, detail: str) -> None:
    trajectory, _ = reachable_trajectory("franka_panda")
    body = {"trajectory": trajectory, "robot": "franka_panda"}
    mutate(body)
    response = client.post("/v1/executions", json=body)
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    assert detail in response.json()["detail"], response.json()
