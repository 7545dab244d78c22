"""What an export reads of a plan: its commands, trajectory and video frames, and the commands sampled at video
times."""

from dataclasses import dataclass

import numpy as np

from services.executor.body import RobotBody
from services.executor.execute import end_effector_array
from shared.ids import created_at
from shared.schemas.commands import RobotCommands
from shared.schemas.trajectory import HandTrajectory
from shared.store import Store
from shared.video import decode_frames


@dataclass(frozen=True)
class PlanData:
    plan_id: str
    commands: RobotCommands
    trajectory: HandTrajectory
    frames: np.ndarray  # (T, H, W, 3) RGB uint8, the plan's video
    frame_times: np.ndarray  # (T,) s, video time of each frame
    video: bytes  # the plan's video.mp4
    start_ns: int  # the plan's creation time, ns since the Unix epoch: time 0 of every stamp

    @classmethod
    def load(cls, store: Store, plan_id: str, commands_name: str = "commands.json") -> "PlanData":
        commands = RobotCommands.model_validate_json(store.get(plan_id, commands_name))
        trajectory = HandTrajectory.model_validate_json(store.get(plan_id, "trajectory.json"))
        video = store.get(plan_id, "video.mp4")
        frames = decode_frames(video)
        return cls(
            plan_id,
            commands,
            trajectory,
            frames,
            frame_times(trajectory, len(frames)),
            video,
            round(created_at(plan_id).timestamp() * 1e9),
        )


def frame_times(trajectory: HandTrajectory, count: int) -> np.ndarray:
    """Video time (s) of each of `count` frames: the trajectory's, which covers every frame of its video."""
    times = np.array([f.t for f in trajectory.frames])
    return times if len(times) == count else np.arange(count) / trajectory.fps


def commanded_at(commands: RobotCommands, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arm joint positions (T, n; rad) and end-effector commands (T, k; m or 0..1) at video times (s), linear
    between the points that follow the video (the lead-in from initial_q has no video time)."""
    following = [i for i, p in enumerate(commands.points) if p.video_time is not None]
    video_time = np.array([commands.points[i].video_time for i in following])

    def at(values: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(times, video_time, values[:, c]) for c in range(values.shape[1])], axis=1)

    arm = np.array([commands.points[i].positions for i in following])
    return at(arm), at(end_effector_array(commands.end_effector)[following])


def hand_joint_positions(body: RobotBody, commands: RobotCommands) -> tuple[list[str], np.ndarray]:
    """The end effector's joint names and positions (M, k) at every command point (m for gripper fingers, rad
    for hand joints)."""
    names = list(body.ee_q)
    index = [body.ee_q[n] for n in names]
    arm = np.array([p.positions for p in commands.points])
    ee = end_effector_array(commands.end_effector)
    return names, np.array([body.configuration(a, e)[index] for a, e in zip(arm, ee)])
