"""Motion scripts of the mesh hand: where the wrist goes, how the hand turns and how far the fingers close, per
frame, for a reach-grasp-lift from one of several directions and for the place-release-retreat that continues it.

Poses and paths are in the scene frame S (the first stage's first camera: OpenCV axes, meters). The table is seen
from a camera pitched down by `Table.pitch_deg`; `up`, `right` and `forward` are its horizontal axes in S.
Closure runs 0 (open hand) .. 1 (closed on the object); the fingers' joint angles blend from OPEN to the video's
closed pose with it, so the thumb-index aperture shrinks monotonically as the hand closes.
"""

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from tests.mesh_hand.kinematics import FingerAngles, HandPose, ThumbAngles

Approach = Literal["from_left", "from_right", "from_far_left", "from_far_right"]
APPROACHES: tuple[Approach, ...] = ("from_left", "from_right", "from_far_left", "from_far_right")
"""Where the hand comes from, seen from the camera; "far" approaches come from the table's far side, toward the
camera."""

F, T = FingerAngles, ThumbAngles
OPEN = HandPose(
    {"index": F(8, 4, 12, 6), "middle": F(10, 0, 14, 8), "ring": F(12, -3, 16, 8), "pinky": F(14, -6, 18, 10)},
    T(5, 0, 5, 5),
)
"""A relaxed open hand: fingers slightly bent and fanned."""
CLOSED_NARROW = HandPose(
    {"index": F(40, 0, 50, 30), "middle": F(42, 0, 48, 30), "ring": F(45, -2, 50, 30), "pinky": F(48, -4, 52, 30)},
    T(15, 0, 25, 40),
)
"""Thumb and index pinching an object about 3.5 cm wide (50th percentile hand); the other fingers follow the
index part of the way."""
CLOSED_WIDE = HandPose(
    {"index": F(40, 0, 50, 30), "middle": F(42, 0, 48, 30), "ring": F(45, -2, 50, 30), "pinky": F(48, -4, 52, 30)},
    T(25, 0, 25, 40),
)
"""The same grip around an object about 4.7 cm wide."""

ROLL_RANGE_DEG = (-30.0, 90.0)
"""Roll of the hand about its fingers from palm down (0) to thumb up (90) and a little past palm down: what the
forearm's pronation and supination reach with some help from the shoulder."""
FRAMES = 49
CLOSING_FRAMES = 7
LIFT_M = 0.08


@dataclass(frozen=True)
class Table:
    """The camera's view of the table."""

    pitch_deg: float
    """How far the camera looks down from the horizontal."""

    @property
    def up(self) -> np.ndarray:
        p = np.radians(self.pitch_deg)
        return np.array([0.0, -np.cos(p), -np.sin(p)])

    @property
    def forward(self) -> np.ndarray:
        p = np.radians(self.pitch_deg)
        return np.array([0.0, -np.sin(p), np.cos(p)])

    @property
    def right(self) -> np.ndarray:
        return np.array([1.0, 0.0, 0.0])


@dataclass(frozen=True)
class HandPath:
    """One video's hand motion in S."""

    wrist: np.ndarray
    """(T, 3) wrist position, meters."""
    rotation: Rotation
    """(T,) hand frame (tests.mesh_hand.anatomy) in S."""
    closure: np.ndarray
    """(T,) 0 open .. 1 closed on the object."""

    def poses(self, closed: HandPose) -> list[HandPose]:
        return [OPEN.blend(closed, c) for c in self.closure]

    def matrices(self) -> np.ndarray:
        """(T, 4, 4) hand frame poses in S."""
        m = np.tile(np.eye(4), (len(self.wrist), 1, 1))
        m[:, :3, :3], m[:, :3, 3] = self.rotation.as_matrix(), self.wrist
        return m


def min_jerk(t: np.ndarray) -> np.ndarray:
    """The minimum-jerk profile from 0 to 1 for t in 0..1 (clipped outside)."""
    t = np.clip(t, 0.0, 1.0)
    return t**3 * (10 - 15 * t + 6 * t**2)


def _ramp(start: float, frames: float) -> np.ndarray:
    return min_jerk((np.arange(FRAMES) - start) / frames)


def grasp_rotation(
    table: Table, approach: Approach, pitch_deg: float, view: np.ndarray, roll_offset_deg: float
) -> Rotation:
    """Hand frame in S at the grasp: fingers along the approach, pitched down by `pitch_deg`, and rolled about
    them so that the back of the hand faces the camera looking along `view` (unit, S), give or take
    `roll_offset_deg`, within ROLL_RANGE_DEG of palm down."""
    heading = {
        "from_left": table.right,
        "from_right": -table.right,
        "from_far_left": (table.right - table.forward) / np.sqrt(2),
        "from_far_right": (-table.right - table.forward) / np.sqrt(2),
    }[approach]
    pitch = np.radians(pitch_deg)
    y = np.cos(pitch) * heading - np.sin(pitch) * table.up
    z = -table.up - np.dot(-table.up, y) * y
    z /= np.linalg.norm(z)
    x = np.cross(y, z)
    # Rolling by r about y turns the palm normal to z cos r + x sin r: furthest along the view at atan2.
    facing = np.degrees(np.arctan2(np.dot(x, view), np.dot(z, view)))
    roll = np.clip(facing + roll_offset_deg, *ROLL_RANGE_DEG)
    return Rotation.from_rotvec(np.radians(roll) * y) * Rotation.from_matrix(np.stack([x, y, z], axis=1))


def reach_grasp_lift(
    grasp_wrist: np.ndarray,
    grasp: Rotation,
    start_offset: np.ndarray,
    table: Table,
    close_frame: int,
    rng: np.random.Generator,
) -> HandPath:
    """Reach from `grasp_wrist + start_offset` to the grasp, close (fully closed at `close_frame`), hold, lift
    by LIFT_M along the table's up while the wrist turns a little."""
    reach_end = close_frame - CLOSING_FRAMES - 1
    reach = _ramp(2, reach_end - 2)[:, None]
    lift_start = close_frame + 3
    lift = _ramp(lift_start, FRAMES - 5 - lift_start)[:, None]
    wrist = grasp_wrist + (1 - reach) * start_offset + lift * LIFT_M * table.up
    start_turn = Rotation.from_rotvec(rng.uniform(-0.25, 0.25, 3)) * grasp
    end_turn = Rotation.from_rotvec(rng.uniform(-0.15, 0.15, 3)) * grasp
    turn_in = Slerp([0, 1], Rotation.concatenate([start_turn, grasp]))(reach[:, 0])
    turn_up = Slerp([0, 1], Rotation.concatenate([grasp, end_turn]))(lift[:, 0])
    rotation = Rotation.concatenate([turn_in[i] if i <= close_frame else turn_up[i] for i in range(FRAMES)])
    closure = _ramp(close_frame - CLOSING_FRAMES, CLOSING_FRAMES)
    return HandPath(wrist, rotation, closure)


def place_release(start: HandPath, table: Table, retreat: np.ndarray, open_frame: int) -> HandPath:
    """Continue `start` from its last frame: lower the held object by LIFT_M, open (first opening frame
    `open_frame`), retreat by `retreat` (meters, S)."""
    lower_end = open_frame - 3
    lower = _ramp(2, lower_end - 2)[:, None]
    leave_start = open_frame + CLOSING_FRAMES + 1
    leave = _ramp(leave_start, FRAMES - 4 - leave_start)[:, None]
    wrist = start.wrist[-1] - lower * LIFT_M * table.up + leave * retreat
    rotation = Rotation.concatenate([start.rotation[-1]] * FRAMES)
    closure = 1 - _ramp(open_frame - 1, CLOSING_FRAMES)
    return HandPath(wrist, rotation, closure)
