"""Hand trajectories for the executor tests, built from a robot's own forward kinematics (so reachable by
construction, and clear of collisions) or from arbitrary poses."""

from functools import cache

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from services.executor.body import load_body
from services.executor.collisions import CollisionChecker
from services.executor.model import RobotModel
from shared.geometry import pose_matrix
from shared.schemas.common import Calibration
from shared.schemas.trajectory import HandTrajectory

FPS = 16.0

FRONT_CAMERA = Calibration(rotation=[[0, 0, -1], [1, 0, 0], [0, -1, 0]], translation=[1.6, 0.0, 0.4])
"""A level camera 1.6 m in front of the robot base, 40 cm up, looking back at it: the whole robot in view."""


def random_calibration(rng: np.random.Generator) -> Calibration:
    """A random proper rotation and a translation within a metre."""
    return Calibration(
        rotation=Rotation.random(random_state=rng.integers(1 << 31)).as_matrix().tolist(),
        translation=rng.uniform(-1, 1, 3).tolist(),
    )


@cache
def _checker(robot: str) -> CollisionChecker:
    body = load_body(robot)
    return CollisionChecker(body, body.profile.table.height)


def collides(robot: RobotModel, q: np.ndarray) -> bool:
    """Whether any configuration of a joint path (frames, nq), gripper or hand open, collides (with itself or
    the profile's table)."""
    checker = _checker(robot.profile.name)
    body = checker.body
    return any(checker.check(body.configuration(qi, body.open_command())).collisions for qi in q)


def joint_path(robot: RobotModel, rng: np.random.Generator, frames: int, speed: float = 0.6) -> np.ndarray:
    """A smooth random joint path (frames, nq) inside the limits and clear of collisions: a few sine components
    around a random configuration, peak joint speed about `speed` rad/s at 16 fps (drawn again while it
    collides)."""
    while collides(robot, q := _sine_path(robot, rng, frames, speed)):
        pass
    return q


def _sine_path(robot: RobotModel, rng: np.random.Generator, frames: int, speed: float) -> np.ndarray:
    margin = 0.15 * (robot.upper - robot.lower)
    centre = rng.uniform(robot.lower + 2 * margin, robot.upper - 2 * margin)
    t = np.arange(frames) / FPS
    q = np.tile(centre, (frames, 1))
    for _ in range(2):
        freq = rng.uniform(0.2, 0.6)
        amp = rng.uniform(0.2, 1.0, robot.nq) * speed / (2 * np.pi * freq * 2)
        q += amp * np.sin(2 * np.pi * freq * t[:, None] + rng.uniform(0, 2 * np.pi, robot.nq))
    return np.clip(q, robot.lower + margin, robot.upper - margin)


def wrist_poses_c0(robot: RobotModel, q: np.ndarray, calibration: Calibration) -> list[pin.SE3]:
    """Palm poses in C0 that put the robot's end effector where forward kinematics of q puts it."""
    m = np.array(calibration.rotation)
    t = np.array(calibration.translation)
    c0_from_r = pin.SE3(m.T, -m.T @ t)
    ee_to_wrist = robot.profile.wrist_to_ee.inverse()
    return [c0_from_r * robot.ee_pose(qi) * ee_to_wrist for qi in q]


def trajectory_from_poses(poses: list[pin.SE3], hand: str = "right", fps: float = FPS) -> HandTrajectory:
    """A minimal lvp.hand_trajectory/v1 document with these palm poses (C0), no retargeting section."""
    frames = []
    previous = None
    for i, pose in enumerate(poses):
        quat = Rotation.from_matrix(pose.rotation).as_quat(scalar_first=True)
        if previous is not None and quat @ previous < 0:
            quat = -quat  # keep the sign continuous, as the contract asks
        previous = quat
        frames.append(
            {
                "index": i,
                "t": i / fps,
                "detected": True,
                "interpolated": False,
                "confidence": 1.0,
                "wrist": {
                    "position": pose.translation.tolist(),
                    "quaternion_wxyz": quat.tolist(),
                    "matrix": pose_matrix(pose.rotation, pose.translation).tolist(),
                },
            }
        )
    return HandTrajectory.model_validate(
        {
            "schema": "lvp.hand_trajectory/v1",
            "fps": fps,
            "frame_count": len(frames),
            "width": 832,
            "height": 480,
            "intrinsics": {"fx": 720.0, "fy": 720.0, "cx": 416.0, "cy": 240.0},
            "intrinsics_source": "default",
            "hand": hand,
            "frames": frames,
        }
    )
