"""A plan as a ROS 2 MCAP file (`mcap` + `mcap-ros2-support`, no ROS install), readable by Foxglove and `ros2 bag`.

Topics (stamps: the plan's creation time plus each message's time in the plan, in ns):
- `/arm_controller/joint_trajectory` (trajectory_msgs/msg/JointTrajectory): the commanded arm trajectory, once.
- `/hand_controller/joint_trajectory` (trajectory_msgs/msg/JointTrajectory): the gripper's finger joints or the
  Inspire hand's 12 joints, on the same time base, once.
- `/wrist_pose` (geometry_msgs/msg/PoseStamped): the human wrist path in the robot base frame, per video frame.
- `/camera/image/compressed` (sensor_msgs/msg/CompressedImage): the plan's video frames as JPEG.
- `/tf` (tf2_msgs/msg/TFMessage): the calibration, base frame -> `camera` (OpenCV optical axes), once.
"""

import io
from typing import Any

import numpy as np
from mcap_ros2.writer import Writer
from PIL import Image
from scipy.spatial.transform import Rotation

from services.executor.body import load_body
from services.executor.exports.plan_data import PlanData, hand_joint_positions
from services.executor.exports.ros2_messages import datatype, definition

CAMERA_FRAME = "camera"
JPEG_QUALITY = 90
TOPICS = {
    "arm": "/arm_controller/joint_trajectory",
    "hand": "/hand_controller/joint_trajectory",
    "wrist": "/wrist_pose",
    "image": "/camera/image/compressed",
    "tf": "/tf",
}


def _stamp(ns: int) -> dict[str, Any]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _duration(seconds: float) -> dict[str, Any]:
    return _stamp(round(seconds * 1e9))


def _quaternion(rotation: np.ndarray) -> dict[str, Any]:
    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    return {"x": float(x), "y": float(y), "z": float(z), "w": float(w)}


def _trajectory(
    stamp: dict[str, Any],
    frame: str,
    names: list[str],
    times: list[float],
    positions: np.ndarray,
    velocities: np.ndarray | None = None,
    accelerations: np.ndarray | None = None,
) -> dict[str, Any]:
    points = []
    for i, t in enumerate(times):
        points.append(
            {
                "positions": positions[i].tolist(),
                "velocities": [] if velocities is None else velocities[i].tolist(),
                "accelerations": [] if accelerations is None else accelerations[i].tolist(),
                "effort": [],
                "time_from_start": _duration(t),
            }
        )
    return {"header": {"stamp": stamp, "frame_id": frame}, "joint_names": names, "points": points}


def _jpeg(frame: np.ndarray) -> bytes:
    out = io.BytesIO()
    Image.fromarray(frame).save(out, format="JPEG", quality=JPEG_QUALITY)
    return out.getvalue()


def mcap_bytes(plan: PlanData) -> bytes:
    """The MCAP file of a plan."""
    commands, trajectory = plan.commands, plan.trajectory
    base = commands.description.base_frame
    start = plan.start_ns
    out = io.BytesIO()
    writer = Writer(out)
    schemas = {
        name: writer.register_msgdef(datatype(name), definition(name))
        for name in (
            "trajectory_msgs/JointTrajectory",
            "geometry_msgs/PoseStamped",
            "sensor_msgs/CompressedImage",
            "tf2_msgs/TFMessage",
        )
    }
    times = [p.time_from_start for p in commands.points]
    arm = _trajectory(
        _stamp(start),
        base,
        commands.joint_names,
        times,
        np.array([p.positions for p in commands.points]),
        np.array([p.velocities for p in commands.points]),
        np.array([p.accelerations for p in commands.points]),
    )
    writer.write_message(TOPICS["arm"], schemas["trajectory_msgs/JointTrajectory"], arm, log_time=start)
    names, hand = hand_joint_positions(load_body(commands.robot), commands)
    writer.write_message(
        TOPICS["hand"],
        schemas["trajectory_msgs/JointTrajectory"],
        _trajectory(_stamp(start), base, names, times, hand),
        log_time=start,
    )
    m, t = np.array(commands.calibration.rotation), np.array(commands.calibration.translation)
    tf = {
        "transforms": [
            {
                "header": {"stamp": _stamp(start), "frame_id": base},
                "child_frame_id": CAMERA_FRAME,
                "transform": {"translation": dict(zip("xyz", t.tolist())), "rotation": _quaternion(m)},
            }
        ]
    }
    writer.write_message(TOPICS["tf"], schemas["tf2_msgs/TFMessage"], tf, log_time=start)
    for frame in trajectory.frames:
        stamp = start + round(frame.t * 1e9)
        wrist = np.array(frame.wrist.matrix)
        pose = {
            "header": {"stamp": _stamp(stamp), "frame_id": base},
            "pose": {
                "position": dict(zip("xyz", (m @ wrist[:3, 3] + t).tolist())),
                "orientation": _quaternion(m @ wrist[:3, :3]),
            },
        }
        writer.write_message(TOPICS["wrist"], schemas["geometry_msgs/PoseStamped"], pose, log_time=stamp)
    for i, image in enumerate(plan.frames):
        stamp = start + round(plan.frame_times[i] * 1e9)
        message = {"header": {"stamp": _stamp(stamp), "frame_id": CAMERA_FRAME}, "format": "jpeg", "data": _jpeg(image)}
        writer.write_message(TOPICS["image"], schemas["sensor_msgs/CompressedImage"], message, log_time=stamp)
    writer.add_metadata("lvp", {"plan_id": plan.plan_id, "robot": commands.robot, "fps": f"{trajectory.fps:g}"})
    writer.finish()
    return out.getvalue()
