"""Collision checks of command points: a path driven into the table, an arm folded into the body, on the real
URDF collision models."""

import numpy as np
import pytest

from services.executor.body import load_body
from services.executor.collisions import CollisionChecker
from services.executor.errors import ExecutionFailed
from services.executor.execute import execute
from services.executor.model import load_robot
from shared.schemas.commands import CollisionPair, ExecutionRequest
from tests.executor.fk_trajectories import joint_path, random_calibration, trajectory_from_poses, wrist_poses_c0


def _request(seed: int) -> ExecutionRequest:
    robot = load_robot("franka_panda")
    q = joint_path(robot, np.random.default_rng(seed), 30)
    calibration = random_calibration(np.random.default_rng(seed + 1))
    trajectory = trajectory_from_poses(wrist_poses_c0(robot, q, calibration))
    return ExecutionRequest(trajectory=trajectory, robot="franka_panda", calibration=calibration)


def test_points_driven_into_a_raised_table_are_reported_and_fail_the_plan() -> None:
    request = _request(21)
    clear = execute(request)
    assert clear.collisions.colliding_points == 0 and clear.collisions.table_height_source == "profile"
    assert clear.collisions.min_distance > 0 and len(clear.collisions.points) == len(clear.points)
    robot = load_robot("franka_panda")
    tcp_z = np.array([robot.ee_pose(np.array(p.positions)).translation[2] for p in clear.points])
    height = float((tcp_z.min() + tcp_z.max()) / 2)  # the lower half of the path goes through the table
    with pytest.raises(ExecutionFailed, match="table") as caught:
        execute(request.model_copy(update={"table_height": height}))
    report = caught.value.commands.collisions
    assert report.table_height == height and report.table_height_source == "request"
    below = {i for i, z in enumerate(tcp_z) if z < height}
    hits = {i for i, p in enumerate(report.points) if any(c.b == "table" for c in p.collisions)}
    assert below and below <= hits
    assert report.colliding_points == len({i for i, p in enumerate(report.points) if p.collisions})
    assert all(report.points[i].min_distance < 0 for i in below)  # the TCP is inside the table: penetration
    assert caught.value.commands.status == "failed" and caught.value.commands.ik.reached_fraction == 1.0
    assert "camera placements" not in str(caught.value)  # the request's own calibration


def test_colliding_commands_on_the_default_placements_say_a_calibration_may_do_better() -> None:
    request = _request(21).model_copy(update={"calibration": None, "table_height": 0.4})  # through the arm's base
    with pytest.raises(ExecutionFailed, match="table") as caught:
        execute(request)
    assert caught.value.commands.calibration_source == "profile"
    assert str(caught.value).endswith(
        "this was the best of the profile's default camera placements, a calibration may do better"
    )


def test_an_arm_rolled_into_the_torso_collides_and_the_comfortable_posture_does_not() -> None:
    body = load_body("g1_inspire")
    checker = CollisionChecker(body, body.profile.table.height)
    rest = checker.check(body.configuration(np.array(body.profile.comfortable_q), body.open_command()))
    assert rest.collisions == [] and rest.min_distance > 0
    inward = np.zeros(7)
    inward[1] = 0.5  # right shoulder roll toward the body
    folded = checker.check(body.configuration(inward, body.open_command()))
    assert CollisionPair(a="torso_link", b="right_elbow_link") in folded.collisions
    assert folded.min_distance < 0


def test_closed_gripper_jaws_touching_each_other_are_not_a_collision() -> None:
    body = load_body("franka_panda")
    checker = CollisionChecker(body, body.profile.table.height)
    closed = checker.check(body.configuration(np.array(body.profile.comfortable_q), np.array([0.0])))
    assert closed.collisions == []
