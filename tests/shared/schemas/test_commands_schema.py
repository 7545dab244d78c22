"""The executor's contracts: malformed trajectories and requests are rejected by validation."""

import copy
import json

import numpy as np
import pinocchio as pin
import pytest
from pydantic import ValidationError

from shared.schemas.commands import ExecutionRequest, RobotCommands
from tests.executor.fk_trajectories import trajectory_from_poses


@pytest.fixture
def trajectory() -> dict:
    poses = [pin.SE3(pin.utils.rotate("z", 0.1 * i), np.array([0.1, 0.0, 0.5 + 0.01 * i])) for i in range(4)]
    return trajectory_from_poses(poses).model_dump(by_alias=True)


def _request(trajectory: dict, **fields: object) -> dict:
    return {"trajectory": trajectory, "robot": "franka_panda", **fields}


def _rejects(document: dict, match: str) -> None:
    with pytest.raises(ValidationError, match=match):
        ExecutionRequest.model_validate(document)


def test_valid_request_passes_through_json(trajectory: dict) -> None:
    text = json.dumps(_request(trajectory, initial_q=[0.0] * 7))
    request = ExecutionRequest.model_validate_json(text)
    assert request.min_reached_fraction == 0.9 and request.calibration is None


def test_wrong_schema(trajectory: dict) -> None:
    trajectory["schema"] = "lvp.hand_trajectory/v2"
    _rejects(_request(trajectory), "schema")


def test_nan_anywhere(trajectory: dict) -> None:
    for path in (("frames", 1, "wrist", "position", 0), ("frames", 2, "t"), ("fps",)):
        broken = copy.deepcopy(trajectory)
        node = broken
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = float("nan")
        _rejects(_request(broken), "finite|greater than")  # NaN fails every bound, too
    # The JSON form (NaN literals) too.
    with pytest.raises(ValidationError, match="finite"):
        ExecutionRequest.model_validate_json(json.dumps(_request(trajectory, initial_q=[float("nan")] * 7)))


def test_non_unit_quaternion(trajectory: dict) -> None:
    trajectory["frames"][1]["wrist"]["quaternion_wxyz"] = [0.9, 0.1, 0.0, 0.0]
    _rejects(_request(trajectory), "unit norm")


def test_non_increasing_time(trajectory: dict) -> None:
    trajectory["frames"][2]["t"] = trajectory["frames"][1]["t"]
    _rejects(_request(trajectory), "strictly increasing")


def test_matrix_inconsistent_with_position(trajectory: dict) -> None:
    trajectory["frames"][0]["wrist"]["matrix"][0][3] += 0.01
    _rejects(_request(trajectory), "does not match position")


def test_matrix_rotation_inconsistent_with_quaternion(trajectory: dict) -> None:
    # The executor follows the quaternion: a matrix that says otherwise is a broken document, not a choice.
    trajectory["frames"][1]["wrist"]["quaternion_wxyz"] = [1.0, 0.0, 0.0, 0.0]
    _rejects(_request(trajectory), "matrix rotation does not match quaternion_wxyz")


def test_frames_in_order_by_index(trajectory: dict) -> None:
    for frame in trajectory["frames"]:
        frame["index"] = 0
    _rejects(_request(trajectory), r"frames\[1\].index is 0")


def _retargeting(n: int) -> dict:
    return {
        "dexterous": {
            "hand": "inspire_right",
            "joint_names": ["a"],
            "joint_angles": [[0.0]] * n,
            "motor_names": ["m"],
            "motor_commands": [[1.0]] * n,
        },
        "gripper": {"width": [0.08] * n, "events": [], "grasp_frames": []},
    }


@pytest.mark.parametrize(
    ("part", "key", "value", "match"),
    [
        ("gripper", "width", [0.08, 0.08, 5.0, 0.08], "less than or equal to 0.08"),
        ("gripper", "width", [0.08, -0.01, 0.08, 0.08], "greater than or equal to 0"),
        ("dexterous", "motor_commands", [[1.0], [7.0], [1.0], [1.0]], "less than or equal to 1"),
        ("gripper", "events", [{"frame": 4, "kind": "close"}], "events names frame 4, past the last one"),
        ("gripper", "events", [{"frame": -1, "kind": "close"}], "greater than or equal to 0"),
        (
            "gripper",
            "grasp_frames",
            [{"frame": 9, "position": [0.0, 0.0, 0.5], "quaternion_wxyz": [1.0, 0.0, 0.0, 0.0]}],
            "grasp_frames names frame 9",
        ),
    ],
)
def test_retargeting_values_within_their_ranges(
    trajectory: dict, part: str, key: str, value: object, match: str
) -> None:
    trajectory["retargeting"] = _retargeting(len(trajectory["frames"]))
    ExecutionRequest.model_validate(_request(trajectory))
    trajectory["retargeting"][part][key] = value
    _rejects(_request(trajectory), match)


def test_camera_motion_must_have_one_entry_per_frame(trajectory: dict) -> None:
    n = len(trajectory["frames"])
    trajectory["camera_motion"] = {
        "score": 0.0,
        "threshold": 1.0,
        "flagged": False,
        "rotations_wxyz": [[1.0, 0.0, 0.0, 0.0]] * n,
        "translation_directions": [[0.0, 0.0, 0.0]] * n,
    }
    ExecutionRequest.model_validate(_request(trajectory))
    trajectory["camera_motion"]["rotations_wxyz"] = trajectory["camera_motion"]["rotations_wxyz"][:2]
    _rejects(_request(trajectory), "camera_motion.rotations_wxyz has 2 entries for 4 frames")


def test_retargeting_must_have_one_entry_per_frame(trajectory: dict) -> None:
    n = len(trajectory["frames"])
    trajectory["retargeting"] = _retargeting(n)
    trajectory["retargeting"]["gripper"]["width"] = [0.08] * (n - 1)
    _rejects(_request(trajectory), "gripper.width has 3 entries for 4 frames")
    trajectory["retargeting"]["gripper"]["width"] = [0.08] * n
    trajectory["retargeting"]["dexterous"]["motor_commands"][2] = [1.0, 1.0]
    _rejects(_request(trajectory), r"motor_commands\[2\] has 2 values for 1 names")


def test_request_fields(trajectory: dict) -> None:
    _rejects({**_request(trajectory), "robot": "none"}, "robot")
    _rejects({**_request(trajectory), "speed": 2}, "Extra inputs")
    _rejects(_request(trajectory, min_reached_fraction=1.5), "min_reached_fraction")
    # 750 (millimetres) would put the table above the arm, where no point can touch it.
    _rejects(_request(trajectory, table_height=750), "within 2 m of the robot frame's origin")
    assert ExecutionRequest.model_validate(_request(trajectory, table_height=-0.75)).table_height == -0.75


def test_robot_commands_rejects_inconsistent_documents() -> None:
    point = {"time_from_start": 0.0, "positions": [0.0], "velocities": [0.0], "accelerations": [0.0], "video_time": 0.0}
    report = {
        "solver": "x",
        "position_tolerance": 1e-3,
        "rotation_tolerance": 1e-2,
        "waypoints": [],
        "reached_fraction": 1.0,
        "min_reached_fraction": 0.9,
        "total_solve_time_ms": 0.0,
        "median_solve_time_ms": 0.0,
        "max_solve_time_ms": 0.0,
    }
    limits = {
        "joints": [],
        "peak_velocity_fraction": 0.0,
        "peak_acceleration_fraction": 0.0,
        "duration": 0.0,
        "lead_in_duration": 0.0,
        "video_duration": 0.0,
        "slowdown": 1.0,
    }
    pose = {"position": [0.0, 0.0, 0.1], "quaternion_wxyz": [1.0, 0.0, 0.0, 0.0]}
    description = {
        "urdf_name": "panda",
        "urdf": "panda.urdf",
        "package": "example-robot-data==6.0.0",
        "attachments": [],
        "base_frame": "b",
        "end_effector_frame": "e",
        "flange_frame": "f",
        "tcp_offset": pose,
        "wrist_to_end_effector": pose,
        "end_effector": {"kind": "parallel_gripper", "finger_joints": ["f1", "f2"], "max_width": 0.08},
    }
    clear = {"min_distance": 0.1, "closest": {"a": "l1", "b": "table"}, "collisions": []}
    collisions = {
        "table_height": 0.0,
        "table_height_source": "profile",
        "margin": 0.002,
        "pairs_checked": 1,
        "points": [clear, clear],
        "colliding_points": 0,
        "min_distance": 0.1,
        "closest": {"a": "l1", "b": "table"},
    }
    document = {
        "schema": "lvp.robot_commands/v1",
        "robot": "franka_panda",
        "description": description,
        "status": "succeeded",
        "collisions": collisions,
        "control_hz": 15.0,
        "joint_names": ["j"],
        "points": [point, {**point, "time_from_start": 0.1}],
        "end_effector": {
            "kind": "parallel_gripper",
            "source": "fallback_open",
            "width": [0.08, 0.08],
            "max_width": 0.08,
        },
        "ik": report,
        "limits": limits,
        "calibration": {"rotation": np.eye(3).tolist()},
        "calibration_source": "request",
    }
    RobotCommands.model_validate(document)
    for change, match in (
        ({"points": [point, point]}, "strictly increasing"),
        ({"joint_names": ["a", "b"]}, "1 positions for 2 joints"),
        ({"end_effector": {**document["end_effector"], "width": [0.08]}}, "1 entries for 2 points"),
        ({"points": [{**point, "velocities": [float("inf")]}, point]}, "finite"),
        ({"collisions": {**collisions, "points": [clear]}}, "collisions has 1 entries for 2 points"),
    ):
        with pytest.raises(ValidationError, match=match):
            RobotCommands.model_validate({**document, **change})
