"""`lvp execute` on real files."""

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from services.executor.cli import main
from services.executor.model import load_robot
from shared.schemas.commands import RobotCommands
from tests.executor.fk_trajectories import (
    joint_path,
    random_calibration,
    trajectory_from_poses,
    wrist_poses_c0,
)


@pytest.fixture
def files(tmp_path: Path) -> tuple[Path, Path]:
    robot = load_robot("franka_panda")
    rng = np.random.default_rng(4)
    calibration = random_calibration(rng)
    trajectory = trajectory_from_poses(wrist_poses_c0(robot, joint_path(robot, rng, 20), calibration))
    (tmp_path / "trajectory.json").write_text(trajectory.model_dump_json(by_alias=True))
    (tmp_path / "calib.json").write_text(calibration.model_dump_json())
    return tmp_path / "trajectory.json", tmp_path / "calib.json"


def test_writes_commands(files: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    trajectory, calibration = files
    q0 = load_robot("franka_panda").comfortable_q
    out = tmp_path / "out" / "commands.json"
    code = main(
        [
            str(trajectory),
            "--robot",
            "franka_panda",
            "--calibration",
            str(calibration),
            "--initial-q",
            ",".join(map(str, q0[:3])),
            *map(str, q0[3:]),
            "-o",
            str(out),
        ]
    )
    assert code == 0
    commands = RobotCommands.model_validate_json(out.read_text())
    assert commands.status == "succeeded" and commands.points[0].positions == pytest.approx(q0.tolist())
    assert "succeeded" in capsys.readouterr().err


def test_failed_plan_still_writes_the_document(files: tuple[Path, Path], tmp_path: Path) -> None:
    trajectory, _ = files
    far = {"rotation": np.eye(3).tolist(), "translation": [10.0, 0.0, 0.0]}
    (tmp_path / "far.json").write_text(json.dumps(far))
    out = tmp_path / "commands.json"
    code = main(
        [str(trajectory), "--robot", "franka_panda", "--calibration", str(tmp_path / "far.json"), "-o", str(out)]
    )
    assert code == 1
    assert RobotCommands.model_validate_json(out.read_text()).status == "failed"


def test_invalid_input_exits_2(files: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    trajectory, _ = files
    document = json.loads(trajectory.read_text())
    document["frames"][0]["wrist"]["quaternion_wxyz"] = [2.0, 0.0, 0.0, 0.0]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(document))
    assert main([str(bad), "--robot", "franka_panda", "-o", str(tmp_path / "c.json")]) == 2
    # One line, naming the field (README: every error is one line on stderr).
    err = capsys.readouterr().err
    assert err.startswith("lvp execute: trajectory.frames.0.wrist: ") and "unit norm" in err and err.count("\n") == 1
    bad.write_text("[")
    assert main([str(bad), "--robot", "franka_panda", "-o", str(tmp_path / "c.json")]) == 2
    assert capsys.readouterr().err.startswith(f"lvp execute: {bad} is not JSON (")
    reflect = tmp_path / "reflect.json"
    reflect.write_text(json.dumps({"rotation": np.diag([1.0, 1.0, -1.0]).tolist()}))
    assert main([str(trajectory), "--robot", "franka_panda", "--calibration", str(reflect)]) == 2
    assert "rotation" in capsys.readouterr().err
    assert not (tmp_path / "c.json").exists()


def test_standard_output(files: tuple[Path, Path], capsys: pytest.CaptureFixture) -> None:
    trajectory, calibration = files
    assert main(
        [str(trajectory), "--robot", "g1_inspire", "--calibration", str(calibration), "--min-reached-fraction", "0"]
    ) in (0, 1)
    assert RobotCommands.model_validate_json(capsys.readouterr().out).robot == "g1_inspire"


def test_pose_helpers_are_consistent() -> None:
    # The test trajectories put the robot's end effector exactly on its forward kinematics.
    robot = load_robot("g1_inspire")
    q = joint_path(robot, np.random.default_rng(0), 3)
    calibration = random_calibration(np.random.default_rng(1))
    wrists = wrist_poses_c0(robot, q, calibration)
    m, t = np.array(calibration.rotation), np.array(calibration.translation)
    for qi, w in zip(q, wrists):
        in_r = pin.SE3(m @ w.rotation, m @ w.translation + t) * robot.profile.wrist_to_ee
        assert np.allclose(in_r.homogeneous, robot.ee_pose(qi).homogeneous)
