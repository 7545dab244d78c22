"""The robot replay on the real renderer (pyrender on EGL): the rendered gripper lies where forward kinematics
puts the end effector, seen through the calibration's camera, the robot moves between frames, and the replay
videos have the plan's size and frame count."""

import numpy as np
import pinocchio as pin
import pytest

from services.executor.body import RobotBody
from services.executor.execute import execute
from services.executor.model import load_robot
from services.executor.replay import configurations, render_replay, renderer_for
from shared.geometry import project
from shared.robots import inspire_hand
from shared.schemas.commands import ExecutionRequest, RobotCommands
from shared.schemas.trajectory import HandTrajectory
from tests.executor.fk_trajectories import FPS, FRONT_CAMERA, joint_path, trajectory_from_poses, wrist_poses_c0

FRAMES = 12
PIXEL_TOLERANCE = 3.0


def _plan(robot_name: str) -> tuple[HandTrajectory, RobotCommands]:
    robot = load_robot(robot_name)
    q = joint_path(robot, np.random.default_rng(5), FRAMES, speed=1.5)
    trajectory = trajectory_from_poses(wrist_poses_c0(robot, q, FRONT_CAMERA))
    return trajectory, execute(ExecutionRequest(trajectory=trajectory, robot=robot_name, calibration=FRONT_CAMERA))


GRIPPER_LINKS = {
    "franka_panda": {"panda_hand", "panda_leftfinger", "panda_rightfinger"},
    "g1_inspire": {inspire_hand.ROOT_LINK} | {j.child for j in inspire_hand.joints("right")},
}


def _gripper_visuals(body: RobotBody) -> set[str]:
    links = GRIPPER_LINKS[body.profile.name]
    return {g.name for g in body.visual.geometryObjects if body.model.frames[g.parentFrame].name in links}


@pytest.mark.parametrize("robot_name", ["franka_panda", "g1_inspire"])
def test_rendered_end_effector_lies_at_its_forward_kinematics_pixel_and_the_robot_moves(robot_name: str) -> None:
    trajectory, commands = _plan(robot_name)
    k = trajectory.intrinsics
    renderer = renderer_for(commands, k, trajectory.width, trajectory.height)
    body = renderer.body
    gripper = _gripper_visuals(body)
    assert gripper
    m, t = np.array(FRONT_CAMERA.rotation), np.array(FRONT_CAMERA.translation)
    data = body.model.createData()
    ee = body.model.getFrameId(body.profile.ee_frame)
    masks = []
    try:
        qs = configurations(body, commands, np.array([f.t for f in trajectory.frames]))
        for q in qs[:: FRAMES // 4]:
            q = q.copy()
            if robot_name == "franka_panda":  # jaws closed, so that the TCP between them is on the gripper
                q[list(body.ee_q.values())] = 0.0
            pin.framesForwardKinematics(body.model, data, q)
            tcp_c0 = m.T @ (data.oMf[ee].translation - t)
            u, v = project(tcp_c0[None], k.fx, k.fy, k.cx, k.cy)[0]
            mask = renderer.segment(q, gripper)
            rows, cols = np.nonzero(mask)
            assert len(rows) > 50, "the gripper is not in view"
            assert np.hypot(cols - u, rows - v).min() <= PIXEL_TOLERANCE
            masks.append(renderer.render(q)[0][..., 3] > 0)
    finally:
        renderer.close()
    assert np.mean(masks[0] != masks[-1]) > 0.002  # the robot's silhouette changed between the first and last frame


def test_replay_videos_have_the_plans_frames_and_size() -> None:
    trajectory, commands = _plan("franka_panda")
    frames = np.full((FRAMES, trajectory.height, trajectory.width, 3), 40, dtype=np.uint8)
    progress: list[float] = []
    replay, side_by_side = render_replay(
        frames, np.arange(FRAMES) / FPS, commands, trajectory.intrinsics, on_frame=progress.append
    )
    assert replay.shape == frames.shape and side_by_side.shape == (FRAMES, trajectory.height, 2 * trajectory.width, 3)
    assert np.array_equal(side_by_side[:, :, : trajectory.width], frames)
    assert np.array_equal(side_by_side[:, :, trajectory.width :], replay)
    drawn = np.any(replay != 40, axis=-1).mean(axis=(1, 2))
    assert np.all(drawn > 0.01)  # the robot covers part of every frame
    assert progress[-1] == 1.0 and len(progress) == FRAMES
