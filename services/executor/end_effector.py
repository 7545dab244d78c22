"""Step 4: end-effector commands on the joint trajectory's time base.

Per-frame values from the trajectory's retargeting are interpolated linearly at each point's video time; lead-in
points (no video time yet) take the first frame's value. Without a retargeting section the documented fallback
is to hold the gripper fully open / every Inspire motor at 1 (open): an open hand is the safe state to approach
with, and it never grips something the plan did not ask for.
"""

import numpy as np

from services.executor.errors import WrongDimension
from services.executor.profile import InspireHand, ParallelGripper, RobotProfile
from shared.errors import InvalidInput
from shared.robots.inspire_hand import raw_command
from shared.schemas.commands import DexterousCommands, GripperCommands
from shared.schemas.trajectory import HandTrajectory


def _at(values: np.ndarray, frame_times: np.ndarray, video_time: np.ndarray) -> np.ndarray:
    """Per-frame values (N, k) interpolated at video times (M,); NaN times take the first frame's value."""
    t = np.where(np.isnan(video_time), frame_times[0], video_time)
    return np.stack([np.interp(t, frame_times, values[:, c]) for c in range(values.shape[1])], axis=1)


def gripper_commands(gripper: ParallelGripper, trajectory: HandTrajectory, video_time: np.ndarray) -> GripperCommands:
    """Gripper width (m) per point, clipped to 0..max_width."""
    frame_times = np.array([f.t for f in trajectory.frames])
    if trajectory.retargeting is None:
        width = np.full(len(video_time), gripper.max_width)
        source = "fallback_open"
    else:
        per_frame = np.asarray(trajectory.retargeting.gripper.width, dtype=float)[:, None]
        if len(per_frame) != len(frame_times):
            raise WrongDimension("retargeting.gripper.width", len(frame_times), len(per_frame))
        width = np.clip(_at(per_frame, frame_times, video_time)[:, 0], 0.0, gripper.max_width)
        source = "retargeting"
    return GripperCommands(source=source, width=width.tolist(), max_width=gripper.max_width)


def _motor_order(hand: InspireHand, names: list[str]) -> list[int]:
    """Column of each of the hand's motors in the trajectory's motor_names."""
    if sorted(names) != sorted(hand.motor_names):
        raise InvalidInput(
            f"retargeting.dexterous.motor_names must be {', '.join(hand.motor_names)} (any order), got {names}",
            motor_names=names,
        )
    return [names.index(m) for m in hand.motor_names]


def inspire_commands(hand: InspireHand, trajectory: HandTrajectory, video_time: np.ndarray) -> DexterousCommands:
    """Normalised (1 open, 0 closed) and firmware (0..1000) motor commands per point, in the hand's motor order."""
    frame_times = np.array([f.t for f in trajectory.frames])
    if trajectory.retargeting is None:
        commands = np.ones((len(video_time), len(hand.motor_names)))
        source = "fallback_open"
    else:
        dex = trajectory.retargeting.dexterous
        if dex.hand != hand.hand:
            raise InvalidInput(
                f"retargeting.dexterous.hand must be {hand.hand} for this robot, got {dex.hand}", hand=dex.hand
            )
        per_frame = np.asarray(dex.motor_commands, dtype=float).reshape(len(dex.motor_commands), -1)
        if per_frame.shape != (len(frame_times), len(dex.motor_names)):
            raise WrongDimension(
                "retargeting.dexterous.motor_commands", len(frame_times) * len(dex.motor_names), per_frame.size
            )
        per_frame = per_frame[:, _motor_order(hand, dex.motor_names)]
        commands = np.clip(_at(per_frame, frame_times, video_time), 0.0, 1.0)
        source = "retargeting"
    return DexterousCommands(
        source=source,
        motor_names=list(hand.motor_names),
        commands=commands.tolist(),
        raw=[[raw_command(c) for c in row] for row in commands],
    )


def end_effector_commands(
    profile: RobotProfile, trajectory: HandTrajectory, video_time: np.ndarray
) -> GripperCommands | DexterousCommands:
    """The profile's end-effector commands at the points' video times (s; NaN during the lead-in)."""
    ee = profile.end_effector
    if isinstance(ee, ParallelGripper):
        return gripper_commands(ee, trajectory, video_time)
    return inspire_commands(ee, trajectory, video_time)
