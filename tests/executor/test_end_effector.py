"""Step 4: gripper and Inspire hand commands on the trajectory points' time base."""

import numpy as np
import pinocchio as pin
import pytest

from services.executor.end_effector import end_effector_commands
from services.executor.robots import PROFILES
from shared.errors import InvalidInput
from shared.robots.inspire_hand import MOTOR_NAMES
from shared.schemas.trajectory import HandTrajectory
from tests.executor.fk_trajectories import trajectory_from_poses


def _trajectory(frames: int = 5) -> HandTrajectory:
    return trajectory_from_poses([pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5])) for _ in range(frames)])


def _with_retargeting(
    trajectory: HandTrajectory, width: list[float], motors: list[list[float]], names: tuple[str, ...] = MOTOR_NAMES
) -> HandTrajectory:
    n = trajectory.frame_count
    document = trajectory.model_dump(by_alias=True)
    document["retargeting"] = {
        "dexterous": {
            "hand": "inspire_right",
            "joint_names": [],
            "joint_angles": [[] for _ in range(n)],
            "motor_names": list(names),
            "motor_commands": motors,
        },
        "gripper": {"width": width, "events": [], "grasp_frames": []},
    }
    return HandTrajectory.model_validate(document)


def test_gripper_width_is_interpolated() -> None:
    trajectory = _with_retargeting(_trajectory(), [0.08, 0.06, 0.0, 0.02, 0.08], [[1.0] * 6] * 5)
    t = np.array([np.nan, 0.0, 1 / 32, 2 / 16, 5 / 32, 4 / 16])
    commands = end_effector_commands(PROFILES["franka_panda"], trajectory, t)
    assert commands.kind == "parallel_gripper" and commands.source == "retargeting"
    assert commands.width == pytest.approx([0.08, 0.08, 0.07, 0.0, 0.01, 0.08])


def test_without_retargeting_the_gripper_and_hand_stay_open() -> None:
    t = np.linspace(0, 0.25, 4)
    gripper = end_effector_commands(PROFILES["franka_panda"], _trajectory(), t)
    assert gripper.source == "fallback_open" and gripper.width == [0.08] * 4
    hand = end_effector_commands(PROFILES["g1_inspire"], _trajectory(), t)
    assert hand.source == "fallback_open" and hand.commands == [[1.0] * 6] * 4 and hand.raw == [[1000] * 6] * 4


def test_inspire_commands_are_reordered_to_the_motor_order() -> None:
    names = list(reversed(MOTOR_NAMES))  # the trajectory lists thumb_rotation first
    motors = [[0.1 * (k + 1) for k in range(6)] for _ in range(5)]
    trajectory = _with_retargeting(_trajectory(), [0.08] * 5, motors, names)
    hand = end_effector_commands(PROFILES["g1_inspire"], trajectory, np.array([0.0, 0.1]))
    assert hand.motor_names == list(MOTOR_NAMES)
    assert hand.commands[0] == pytest.approx([0.6, 0.5, 0.4, 0.3, 0.2, 0.1])
    assert hand.raw[0] == [600, 500, 400, 300, 200, 100]


def test_inspire_rejects_unknown_motor_names() -> None:
    trajectory = _with_retargeting(_trajectory(), [0.08] * 5, [[1.0] * 6] * 5, ["a", "b", "c", "d", "e", "f"])
    with pytest.raises(InvalidInput, match="motor_names"):
        end_effector_commands(PROFILES["g1_inspire"], trajectory, np.array([0.0]))
