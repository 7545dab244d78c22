"""What the stub hand does in one stage, drawn from the seed: reach, grasp and lift, or place, release and retreat.

A stage's motion is a handful of keyframes joined with minimum-jerk interpolation. Random draws are retried (with
smaller moves each time) until the whole hand stays in the image, in front of the camera and not edge-on.
Camera frame: OpenCV axes, meters; the table is a plane seen by a camera pitched down by CAMERA_PITCH.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from services.planner.backends.base import FRAMES_PER_STAGE
from services.planner.backends.stub.hand_model import finger_chains, pose_hand
from services.planner.backends.stub.track import HandTrack, Key, interpolate
from shared.schemas.common import Intrinsics

CAMERA_PITCH = np.radians(35.0)
UP = np.array([0.0, -np.cos(CAMERA_PITCH), -np.sin(CAMERA_PITCH)])
"""World up in the camera frame: lifts go this way."""
AHEAD = np.array([0.0, -np.sin(CAMERA_PITCH), np.cos(CAMERA_PITCH)])
"""Along the table away from the camera; with the camera's x it spans the table plane."""
BASE = Rotation.from_matrix(np.array([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]))
"""H to camera for the back of the hand facing the camera, fingers up (the palm faces into the scene)."""
HAND_LENGTH = 0.19
"""Wrist to middle fingertip, meters: sets the depth at which the hand has a chosen size in pixels."""
PINCH = finger_chains(np.ones(1))[0][0, :2, 3].mean(axis=0)
"""Midpoint of the thumb and index tips at full closure, in H: where the grasped object sits."""

CLOSE_FRAMES = 6
"""Frames the fingers take to close or open (0.375 s at 16 fps)."""
HOLD_FRAMES = 2
"""Frames the hand rests between reaching and closing, or placing and opening."""
MARGIN_PX = 22.0
"""Every keypoint stays this far inside the image, pixels (fingers are about that thick)."""
MIN_FACING = np.cos(np.radians(55.0))
"""The palm plane stays within 55 degrees of facing the camera, so the hand never shows only its edge."""
MAX_TURN = np.radians(60.0)
"""A new reach from a resting hand turns the wrist by at most this much."""
TRIES = 60


@dataclass(frozen=True)
class Approach:
    """A family of reaches: the direction the fingers point on screen, degrees clockwise from up."""

    name: str
    turn: tuple[float, float]


APPROACHES = (
    Approach("from_right", (-100.0, -70.0)),
    Approach("from_lower_right", (-65.0, -35.0)),
    Approach("from_below", (-30.0, 10.0)),
)
"""Reaches a right hand makes with its back to the camera; fingers pointing up-right would need a twisted arm."""


@dataclass(frozen=True)
class Motion:
    """The new frames of a stage and what happens in them."""

    track: HandTrack
    """Poses of frames `first` .. FRAMES_PER_STAGE - 1."""
    name: str
    close_frames: list[int]
    """Frames at which the fingers have just closed fully on the object (closure reaches 1)."""
    open_frames: list[int]
    """Frames at which the fingers have just begun to open (closure first below 1): the release."""
    holding: bool
    """Whether the hand holds the object at the stage's end."""
    height: float
    """How far (m, along UP) the held object is above where it was picked up; 0 when not holding."""


class MotionPlanner:
    """Draws stage motions that keep the hand visible through one camera."""

    def __init__(self, intrinsics: Intrinsics, width: int, height: int) -> None:
        self.k, self.width, self.height = intrinsics, width, height

    def plan(self, rng: np.random.Generator, first: int, start: Key | None, holding: bool, height: float) -> Motion:
        """Motion of frames `first`..48 from `start`, the pose at frame first - 1 (None when there is none: the
        first stage draws its starting pose too). `holding` and `height` come from the previous stage."""
        frames = np.arange(first, FRAMES_PER_STAGE)
        origin = start.frame if start is not None else first

        def draw(scale: float) -> Motion:
            if holding and start is not None:
                return self._place(rng, frames, start, height, scale)
            return self._reach(rng, frames, origin, start, scale)

        # Later tries shrink every move, down to none: from a pose that fits, standing still fits.
        for attempt in range(TRIES):
            motion = draw(max(1.0 - attempt / (TRIES / 2), 0.0))
            if self.fits(motion.track):
                return motion
        return draw(0.0) if start is not None else self._reach(rng, frames, origin, None, 0.0, central=True)

    def _reach(
        self,
        rng: np.random.Generator,
        frames: np.ndarray,
        origin: int,
        start: Key | None,
        scale: float,
        central: bool = False,
    ) -> Motion:
        """Reach for an object at a random point of the image, close on it and lift it; `central` is the fallback
        of a first stage: a middling reach to the image centre."""
        approach = APPROACHES[1] if central else APPROACHES[rng.integers(len(APPROACHES))]
        turn, roll, pitch = rng.uniform(*approach.turn), rng.uniform(-20.0, 35.0), rng.uniform(5.0, 30.0)
        u, v, size_px = rng.uniform(0.3, 0.7), rng.uniform(0.35, 0.72), rng.uniform(170.0, 240.0)
        if central:
            turn, roll, pitch, u, v, size_px = -40.0, -20.0, 10.0, 0.5, 0.55, 200.0
        grasp = (
            Rotation.from_euler("z", turn, degrees=True) * BASE * Rotation.from_euler("YX", [roll, pitch], degrees=True)
        )
        if start is not None:
            turn_by = (start.rotation.inv() * grasp).as_rotvec()
            # A person turns the wrist by at most MAX_TURN between two grasps; smaller tries move less.
            turn_by *= scale * min(1.0, MAX_TURN / max(float(np.linalg.norm(turn_by)), 1e-9))
            grasp = start.rotation * Rotation.from_rotvec(turn_by)
        z = self.k.fx * HAND_LENGTH / size_px
        target = z * np.array([(u * self.width - self.k.cx) / self.k.fx, (v * self.height - self.k.cy) / self.k.fy, 1])
        at_object = target - grasp.apply(PINCH)
        if start is not None:
            at_object = start.position + scale * (at_object - start.position)
        else:
            back = rng.uniform(0.08, 0.16) * scale * grasp.apply([0.0, 1.0, 0.0])
            start = Key(
                origin,
                at_object - back + rng.uniform(-0.04, 0.02) * scale * np.array([0.0, 0.0, 1.0]),
                grasp * _jitter(rng, 8.0 * scale),
                0.0,
            )
        lift = rng.uniform(0.04, 0.10) * scale
        shift = rng.uniform(0.0, 0.08) * scale * _on_table(rng.uniform(0.0, 2.0 * np.pi))
        span = frames[-1] - origin
        reached = origin + round(0.4 * span)
        closed = reached + CLOSE_FRAMES
        keys = [
            start,
            Key(reached, at_object, grasp, 0.0),
            Key(closed, at_object, grasp, 1.0),
            Key(closed + HOLD_FRAMES, at_object, grasp, 1.0),
            Key(int(frames[-1]), at_object + lift * UP + shift, grasp * _jitter(rng, 5.0 * scale), 1.0),
        ]
        return Motion(interpolate(keys, frames), f"reach-grasp-lift/{approach.name}", [closed], [], True, lift)

    def _place(self, rng: np.random.Generator, frames: np.ndarray, start: Key, height: float, scale: float) -> Motion:
        """Carry the held object along the table and set it down, open the fingers and draw the hand back."""
        shift = rng.uniform(0.04, 0.12) * scale * _on_table(rng.uniform(0.0, 2.0 * np.pi))
        lowered = height * scale
        placed = start.position - lowered * UP + shift
        rotation = start.rotation * _jitter(rng, 5.0 * scale)
        back = rng.uniform(0.05, 0.09) * scale * rotation.apply([0.0, 1.0, 0.0])
        span = frames[-1] - start.frame
        down = start.frame + round(0.4 * span)
        release = down + HOLD_FRAMES
        keys = [
            start,
            Key(down, placed, rotation, 1.0),
            Key(release, placed, rotation, 1.0),
            Key(release + CLOSE_FRAMES, placed, rotation, 0.0),
            Key(int(frames[-1]), placed - back + 0.03 * scale * UP, rotation * _jitter(rng, 6.0 * scale), 0.0),
        ]
        return Motion(interpolate(keys, frames), "place-release-retreat", [], [release + 1], False, 0.0)

    def fits(self, track: HandTrack) -> bool:
        """Whether every keypoint is in the image (MARGIN_PX inside) at a sane depth and the palm is not edge-on."""
        hand = pose_hand(track.position, track.quaternion, track.closure)
        points = hand.keypoints
        depth = points[..., 2]
        if depth.min() < 0.25 or depth.max() > 1.5 or hand.forearm[..., 2].min() < 0.08:
            return False
        u = self.k.fx * points[..., 0] / depth + self.k.cx
        v = self.k.fy * points[..., 1] / depth + self.k.cy
        inside = (
            (u.min() >= MARGIN_PX)
            & (u.max() <= self.width - MARGIN_PX)
            & (v.min() >= MARGIN_PX)
            & (v.max() <= self.height - MARGIN_PX)
        )
        sight = points[:, 0] / np.linalg.norm(points[:, 0], axis=1, keepdims=True)
        facing = np.abs(np.einsum("ti,ti->t", hand.palm_normal, sight))
        return bool(inside and facing.min() >= MIN_FACING)


def _on_table(angle: float) -> np.ndarray:
    """Unit direction in the table plane at `angle` (rad) from the camera's x toward AHEAD."""
    return np.cos(angle) * np.array([1.0, 0.0, 0.0]) + np.sin(angle) * AHEAD


def _jitter(rng: np.random.Generator, degrees: float) -> Rotation:
    """A small random rotation, about `degrees` per axis."""
    return Rotation.from_rotvec(rng.normal(0.0, np.radians(degrees), 3))
