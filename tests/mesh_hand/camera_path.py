"""Camera paths of the mesh hand videos: still, a slow pan, or a pan with hand-held shake.

The camera turns about its own centre (no translation), so the background, drawn at infinity, moves by the
homography K R K^-1 and the truth needs only a rotation per frame. Rotations are of each frame's camera in the
scene frame S: p_S = R_t p_t.
"""

from typing import Literal

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

CameraMotion = Literal["still", "pan", "shake"]
PAN_DEG = (1.0, 3.0)
"""Range of a pan's total turn over one video, degrees."""
SHAKE_DEG = 0.25
"""Standard deviation of the shake's jitter about each axis, degrees (sub-degree, as a steadied hand-held camera)."""
SHAKE_SMOOTH_FRAMES = 1.5


def camera_path(motion: CameraMotion, frames: int, rng: np.random.Generator, start: Rotation | None = None) -> Rotation:
    """(frames,) camera rotations in S, the first one `start` (identity when None)."""
    turn = np.zeros((frames, 3))
    if motion in ("pan", "shake"):
        direction = np.array([rng.normal(0, 0.4), rng.normal(0, 1.0), 0.0])
        # Mostly a yaw (about the camera's y), some tilt, no roll.
        direction /= np.linalg.norm(direction)
        amount = np.radians(rng.uniform(*PAN_DEG))
        s = np.linspace(0.0, 1.0, frames)
        turn += np.outer(amount * (3 * s**2 - 2 * s**3), direction)
    if motion == "shake":
        jitter = gaussian_filter1d(rng.normal(0.0, 1.0, (frames, 3)), SHAKE_SMOOTH_FRAMES, axis=0)
        jitter *= np.radians(SHAKE_DEG) / jitter.std(axis=0)
        turn += jitter - jitter[0]
    return (Rotation.identity() if start is None else start) * Rotation.from_rotvec(turn)
