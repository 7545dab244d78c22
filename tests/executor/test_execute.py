"""The whole executor on the real models: trajectories built from forward kinematics (reachable by
construction) and arbitrary ones, through `execute`."""

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from services.executor.errors import (
    ExecutionFailed,
    NotARotation,
    NotWithinLimits,
    WrongDimension,
)
from services.executor.execute import execute
from services.executor.model import load_robot
from services.executor.robots import PROFILES
from shared.errors import InvalidInput, StageFailed
from shared.schemas.commands import ExecutionRequest, RobotCommands
from shared.schemas.common import Calibration
from tests.executor.command_checks import check_follows_aligned_path, check_limits
from tests.executor.fk_trajectories import (
    joint_path,
    random_calibration,
    trajectory_from_poses,
    wrist_poses_c0,
)

ROBOTS = sorted(PROFILES)


def _request(robot: str, q: np.ndarray, seed: int, **fields: object) -> tuple[ExecutionRequest, Calibration]:
    model = load_robot(robot)
    calibration = random_calibration(np.random.default_rng(seed))
    trajectory = trajectory_from_poses(wrist_poses_c0(model, q, calibration))
    return ExecutionRequest(trajectory=trajectory, robot=robot, calibration=calibration, **fields), calibration


def _run(request: ExecutionRequest) -> RobotCommands:
    """The commands document, also when the plan fails (it is carried by the error)."""
    try:
        return execute(request)
    except ExecutionFailed as failed:
        return failed.commands


@pytest.mark.parametrize("seed", [11, 13])
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_commands_follow_the_aligned_wrist_path_within_the_reported_residuals(robot_name: str, seed: int) -> None:
    robot = load_robot(robot_name)
    q_true = joint_path(robot, np.random.default_rng(seed), 49)
    request, calibration = _request(robot_name, q_true, seed=seed + 1)
    commands = execute(request)
    assert commands.status == "succeeded" and commands.ik.reached_fraction == 1.0
    assert commands.calibration == calibration and commands.calibration_source == "request"
    check_limits(robot, commands, None)
    check_follows_aligned_path(robot, request.trajectory, commands)


@st.composite
def requests(draw: st.DrawFn) -> tuple[ExecutionRequest, np.ndarray | None]:
    """Reachable (forward kinematics of a random path) or arbitrary (random poses, mostly out of reach)."""
    robot_name = draw(st.sampled_from(ROBOTS))
    robot = load_robot(robot_name)
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    frames = draw(st.integers(1, 30))
    initial = rng.uniform(robot.lower, robot.upper) if draw(st.booleans()) else None
    fields = {"initial_q": initial.tolist() if initial is not None else None}
    if draw(st.booleans()):
        request, _ = _request(
            robot_name, joint_path(robot, rng, frames, speed=draw(st.floats(0.1, 4.0))), seed, **fields
        )
        return request, initial
    poses = [
        pin.SE3(Rotation.random(random_state=rng.integers(1 << 31)).as_matrix(), rng.uniform(-1.5, 1.5, 3))
        for _ in range(frames)
    ]
    calibration = random_calibration(rng) if draw(st.booleans()) else None
    return ExecutionRequest(
        trajectory=trajectory_from_poses(poses), robot=robot_name, calibration=calibration, **fields
    ), initial


@settings(max_examples=24, deadline=None)
@given(requests())
def test_every_emitted_point_is_within_limits(case: tuple[ExecutionRequest, np.ndarray | None]) -> None:
    request, initial = case
    commands = _run(request)
    RobotCommands.model_validate(commands.model_dump(by_alias=True))  # the document is valid as JSON
    check_limits(load_robot(request.robot), commands, initial)
    too_few = commands.ik.reached_fraction < request.min_reached_fraction
    assert (commands.status == "failed") == (too_few or commands.collisions.colliding_points > 0)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_unreachable_plan_fails_with_its_report(robot_name: str) -> None:
    robot = load_robot(robot_name)
    q = joint_path(robot, np.random.default_rng(3), 20)
    poses_r = [robot.ee_pose(qi) for qi in q]
    far = pin.SE3(np.eye(3), np.array([5.0, 0.0, 0.0]))
    poses_r[5:] = [far * p for p in poses_r[5:]]  # 15 of 20 waypoints moved 5 m away
    identity = Calibration(rotation=np.eye(3).tolist())
    wrist = robot.profile.wrist_to_ee.inverse()
    trajectory = trajectory_from_poses([p * wrist for p in poses_r])
    request = ExecutionRequest(trajectory=trajectory, robot=robot_name, calibration=identity)
    with pytest.raises(ExecutionFailed) as caught:
        execute(request)
    error = caught.value
    assert isinstance(error, StageFailed) and error.status == 422
    assert error.commands.status == "failed" and "5-19" in error.commands.reason
    assert error.data["unreached_frames"] == list(range(5, 20))
    assert error.commands.ik.reached_fraction == pytest.approx(0.25)
    check_limits(robot, error.commands, None)
    # The same plan passes when the caller accepts a low reach.
    relaxed = execute(request.model_copy(update={"min_reached_fraction": 0.2}))
    assert relaxed.status == "succeeded" and relaxed.reason is None


def test_initial_q_is_checked_against_the_robot() -> None:
    robot = load_robot("franka_panda")
    request, _ = _request("franka_panda", joint_path(robot, np.random.default_rng(0), 5), seed=0)
    with pytest.raises(WrongDimension) as short:
        execute(request.model_copy(update={"initial_q": [0.0] * 6}))
    assert short.value.status == 422 and short.value.data == {"field": "initial_q", "expected": 7, "got": 6}
    beyond = robot.comfortable_q.copy()
    beyond[3] = 0.5  # joint 4's upper limit is -0.0698
    with pytest.raises(NotWithinLimits) as outside:
        execute(request.model_copy(update={"initial_q": beyond.tolist()}))
    assert outside.value.data == {"joint": "panda_joint4", "value": 0.5, "lower": -3.0718, "upper": -0.0698}


def test_non_rotation_calibration_is_invalid_input() -> None:
    robot = load_robot("g1_inspire")
    request, _ = _request("g1_inspire", joint_path(robot, np.random.default_rng(0), 5), seed=0)
    bad = Calibration(rotation=(2 * np.eye(3)).tolist())
    with pytest.raises(NotARotation) as caught:
        execute(request.model_copy(update={"calibration": bad}))
    assert isinstance(caught.value, InvalidInput) and caught.value.status == 422


def test_left_hand_cannot_drive_a_right_inspire_hand() -> None:
    robot = load_robot("g1_inspire")
    request, _ = _request("g1_inspire", joint_path(robot, np.random.default_rng(0), 5), seed=0)
    left = request.trajectory.model_copy(update={"hand": "left"})
    with pytest.raises(InvalidInput, match="right hand"):
        execute(request.model_copy(update={"trajectory": left}))


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_default_calibration_is_one_of_the_profiles_placements_and_reproduces_the_commands(robot_name: str) -> None:
    robot = load_robot(robot_name)
    request, _ = _request(robot_name, joint_path(robot, np.random.default_rng(0), 12), seed=0)
    default = request.model_copy(update={"calibration": None})
    commands = _run(default)
    assert commands.calibration_source == "profile"
    positions = np.array([f.wrist.position for f in request.trajectory.frames])
    assert commands.calibration in robot.profile.default_calibration.candidates(positions)
    # The kept placement was solved as if it had been given: the same calibration in a request, the same commands.
    again = _run(default.model_copy(update={"calibration": commands.calibration}))
    assert again.calibration_source == "request"
    assert again.points == commands.points
    untimed = {"solve_time_ms"}
    assert [w.model_dump(exclude=untimed) for w in again.ik.waypoints] == [
        w.model_dump(exclude=untimed) for w in commands.ik.waypoints
    ]


def test_unreachable_default_placements_say_so() -> None:
    robot = load_robot("g1_inspire")
    poses = [pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.6 * i])) for i in range(6)]  # 3 m of straight-up reach
    request = ExecutionRequest(trajectory=trajectory_from_poses(poses), robot="g1_inspire")
    with pytest.raises(ExecutionFailed, match="default camera placements") as caught:
        execute(request)
    check_limits(robot, caught.value.commands, None)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_description_names_the_frames_and_the_tcp_offset_that_forward_kinematics_gives(robot_name: str) -> None:
    robot = load_robot(robot_name)
    request, _ = _request(robot_name, joint_path(robot, np.random.default_rng(4), 6), seed=4)
    description = execute(request).description
    assert description.base_frame == robot.profile.base_frame and description.package.startswith("example-robot-data==")
    q = robot.comfortable_q
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    flange = data.oMf[robot.model.getFrameId(description.flange_frame)]
    ee = data.oMf[robot.model.getFrameId(description.end_effector_frame)]
    offset = description.tcp_offset
    tcp = pin.XYZQUATToSE3(np.r_[offset.position, offset.quaternion_wxyz[1:], offset.quaternion_wxyz[0]])
    assert (flange * tcp).isApprox(ee, 1e-9)


def test_models_are_loaded_once() -> None:
    assert load_robot("franka_panda") is load_robot("franka_panda")


@pytest.mark.parametrize("with_initial_q", [False, True])
def test_single_frame_trajectory(with_initial_q: bool) -> None:
    robot = load_robot("g1_inspire")
    q = joint_path(robot, np.random.default_rng(8), 1)
    initial = robot.comfortable_q if with_initial_q else None
    request, _ = _request("g1_inspire", q, seed=8, initial_q=None if initial is None else initial.tolist())
    commands = execute(request)
    check_limits(robot, commands, initial)
    assert commands.limits.video_duration == 0.0 and commands.limits.slowdown == 1.0
    if initial is None:
        assert len(commands.points) == 1  # nothing to move: one point at rest
    else:
        assert len(commands.points) > 1 and commands.limits.lead_in_duration > 0
    assert commands.points[-1].video_time == 0.0
