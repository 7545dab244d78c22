"""A hand's pose over the frames of a stage, and its interpolation between keyframes.

Poses are in the camera frame (OpenCV axes, meters): the wrist joint (origin of the hand frame H, hand_model), the
rotation from H to the camera as a w, x, y, z quaternion, and the finger closure 0 (open) .. 1 (pinch).
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


@dataclass(frozen=True)
class HandTrack:
    """T frames of hand pose."""

    position: np.ndarray
    """(T, 3) wrist joint (origin of H), camera frame, meters."""
    quaternion: np.ndarray
    """(T, 4) H-to-camera rotation, w x y z."""
    closure: np.ndarray
    """(T,) finger closure, 0 open .. 1 closed on the object."""

    def __len__(self) -> int:
        return len(self.closure)

    def key(self, i: int, frame: int) -> "Key":
        """Frame i of this track as a keyframe at `frame`."""
        rotation = Rotation.from_quat(self.quaternion[i], scalar_first=True)
        return Key(frame, self.position[i].copy(), rotation, float(self.closure[i]))

    @staticmethod
    def empty() -> "HandTrack":
        return HandTrack(np.empty((0, 3)), np.empty((0, 4)), np.empty(0))

    @staticmethod
    def concat(parts: list["HandTrack"]) -> "HandTrack":
        return HandTrack(
            np.concatenate([p.position for p in parts]),
            np.concatenate([p.quaternion for p in parts]),
            np.concatenate([p.closure for p in parts]),
        )


@dataclass(frozen=True)
class Key:
    """The pose the hand reaches at `frame` (an index within the stage)."""

    frame: int
    position: np.ndarray
    rotation: Rotation
    closure: float


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk time scaling on 0..1: zero velocity and acceleration at both ends, as in human reaching."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def interpolate(keys: list[Key], frames: np.ndarray) -> HandTrack:
    """Poses at `frames` (indices within the stage) moving between consecutive keys with minimum jerk.

    Keys (at least two) must have increasing frames; frames before the first or after the last key hold its pose.
    """
    if len(keys) < 2 or any(k1.frame <= k0.frame for k0, k1 in zip(keys[:-1], keys[1:])):
        raise ValueError(f"keys need increasing frames, got {[k.frame for k in keys]}")
    position = np.empty((len(frames), 3))
    quaternion = np.empty((len(frames), 4))
    closure = np.empty(len(frames))
    for k0, k1 in zip(keys[:-1], keys[1:]):
        last = k1 is keys[-1]
        span = (frames >= k0.frame) & ((frames <= k1.frame) if last else (frames < k1.frame))
        if k0 is keys[0]:
            span |= frames < k0.frame
        if last:
            span |= frames > k1.frame
        s = min_jerk((frames[span] - k0.frame) / (k1.frame - k0.frame))
        position[span] = k0.position + s[:, None] * (k1.position - k0.position)
        slerp = Slerp([0.0, 1.0], Rotation.concatenate([k0.rotation, k1.rotation]))
        quaternion[span] = slerp(s).as_quat(scalar_first=True)
        closure[span] = k0.closure + s * (k1.closure - k0.closure)
    return HandTrack(position, quaternion, closure)
