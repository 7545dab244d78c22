"""A small plan for the export tests: commands from a reachable FK path, its trajectory, and synthetic frames."""

import numpy as np

from services.executor.execute import execute
from services.executor.exports.plan_data import PlanData
from services.executor.model import load_robot
from shared.ids import new_id
from shared.schemas.commands import ExecutionRequest
from shared.video import encode_mp4
from tests.executor.fk_trajectories import FRONT_CAMERA, joint_path, trajectory_from_poses, wrist_poses_c0


def small_plan(robot_name: str, frames: int = 10, width: int = 96, height: int = 64) -> PlanData:
    robot = load_robot(robot_name)
    q = joint_path(robot, np.random.default_rng(2), frames)
    trajectory = trajectory_from_poses(wrist_poses_c0(robot, q, FRONT_CAMERA))
    commands = execute(ExecutionRequest(trajectory=trajectory, robot=robot_name, calibration=FRONT_CAMERA))
    rng = np.random.default_rng(0)
    images = rng.integers(0, 255, (frames, height, width, 3), dtype=np.uint8)
    times = np.array([f.t for f in trajectory.frames])
    video = encode_mp4(images, trajectory.fps)
    return PlanData(new_id("pl"), commands, trajectory, images, times, video, 1_800_000_000_000_000_000)
