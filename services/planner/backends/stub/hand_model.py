"""Kinematics of the stub's articulated right hand: wrist pose + finger closure -> 21 keypoints and limb capsules.

Hand frame H (right hand, meters): origin at the wrist joint, +x radial (toward the thumb), +y distal (toward
the fingers), +z volar (out of the palm). The palm is rigid; each finger is a chain of three phalanges hinged at
MCP/PIP/DIP (thumb: CMC/MCP/IP), flexing toward +z of its own segment frame. Keypoints, in MediaPipe Hands order,
are the joint centres (tips 3 mm short of the fingertip surface) moved by LANDMARK_OFFSETS to where MediaPipe's
landmarks fall on this hand.

Sizes are an adult hand's: wrist landmark to middle MCP 9.1 cm, middle finger MCP to tip 8.1 cm along its joints,
8 cm across the knuckles.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

TIP_INSET = 0.003
"""Fingertip keypoint to fingertip surface along the distal phalanx, meters."""


@dataclass(frozen=True)
class Finger:
    """One chain of three phalanges in H, meters and radians."""

    base: tuple[float, float, float]
    """MCP (thumb: CMC) joint centre in H."""
    lengths: tuple[float, float, float]
    """Joint-to-joint lengths; the last ends at the tip keypoint."""
    radii: tuple[float, float, float]
    """Capsule radius of each phalanx."""
    rest: tuple[tuple[float, float, float], tuple[float, float, float]]
    """Columns y (along the finger) and z (flexion side) of the chain's zero-angle frame, in H."""
    open_angles: tuple[float, float, float, float]
    """Spread (about the chain's z), then flexion of the three joints (about their x), open hand."""
    closed_angles: tuple[float, float, float, float]
    """The same at full closure (the pinch grasp)."""


_FLAT = ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
# The closed pose is a precision pinch: thumb and index (bent mostly at its MCP) meet on a 2 cm object while the
# other fingers stay nearly straight and close ranks. With the other fingers curled too, the back of the hand showed
# only a stump, and MediaPipe lost the hand in half the closed frames. The thumb's closed angles were fitted
# (Nelder-Mead, offline) to put its tip pad to pad with the index tip.
FINGERS: tuple[Finger, ...] = (
    Finger(
        (0.022, 0.026, 0.010),
        (0.046, 0.033, 0.026),
        (0.0125, 0.0105, 0.0095),
        ((0.75, 0.65, 0.05), (-0.60, 0.45, 0.65)),
        (0.0, 0.10, 0.10, 0.10),
        (-0.200, 0.851, 0.001, -0.004),
    ),
    Finger(
        (0.027, 0.092, 0.0),
        (0.039, 0.023, 0.019),
        (0.0092, 0.0082, 0.0074),
        _FLAT,
        (0.12, 0.12, 0.15, 0.08),
        (0.02, 0.62, 0.45, 0.20),
    ),
    Finger(
        (0.006, 0.097, 0.0),
        (0.041, 0.025, 0.019),
        (0.0095, 0.0085, 0.0076),
        _FLAT,
        (0.0, 0.10, 0.14, 0.08),
        (0.0, 0.12, 0.16, 0.10),
    ),
    Finger(
        (-0.013, 0.093, 0.0),
        (0.038, 0.024, 0.019),
        (0.0088, 0.0080, 0.0072),
        _FLAT,
        (-0.10, 0.12, 0.16, 0.10),
        (-0.04, 0.14, 0.18, 0.12),
    ),
    Finger(
        (-0.029, 0.083, 0.0),
        (0.030, 0.019, 0.017),
        (0.0078, 0.0070, 0.0064),
        _FLAT,
        (-0.24, 0.16, 0.18, 0.12),
        (-0.10, 0.18, 0.20, 0.14),
    ),
)
"""Thumb, index, middle, ring, pinky: the order of MediaPipe's keypoints 1-4, 5-8, 9-12, 13-16, 17-20."""

PALM_RADIUS = 0.012
"""Half the palm's thickness: the palm is a flat slab of this half-thickness with rounded edges, meters."""
PALM_OUTLINE = np.array(
    [
        (-0.018, -0.004),
        (0.016, -0.004),
        (0.024, 0.050),
        FINGERS[1].base[:2],
        FINGERS[2].base[:2],
        FINGERS[3].base[:2],
        FINGERS[4].base[:2],
        (-0.031, 0.040),
    ]
)
"""Palm outline in the plane z = 0 of H, through the MCP joints, counterclockwise seen from the back, meters."""
WEB_ANCHOR = np.array([0.024, 0.063, 0.0])
"""Point on the index metacarpal where the thumb-index web ends, in H, meters."""
THENAR_BASE, THENAR_REACH, THENAR_RADIUS = np.array([0.012, 0.006, 0.006]), 0.6, 0.015
"""The thenar eminence, the flesh that holds the thumb's metacarpal to the palm: a capsule from THENAR_BASE (in H)
to THENAR_REACH of the way from the thumb's CMC to its MCP, meters."""
FOREARM_EXTENSION = np.radians(5.0)
"""The wrist's dorsal extension: the forearm leaves the wrist toward -y tilted toward +z (volar) by this angle."""
FOREARM = ((0.022, 0.14, 0.027, 0.50), (0.12, 0.45, 0.040, 0.80))
"""Forearm capsules: (start, end) distances from the wrist along the forearm, half-width (along x of H), and
thickness-to-width ratio of the elliptic cross-section, meters: the bare wrist (about 5.4 x 2.7 cm), then the
sleeve, whose rounded cuff begins 8 cm up the forearm."""

LANDMARK_OFFSETS = (
    np.array(
        [
            (-5.2, 6.0),
            (8.1, 1.7),
            (-1.1, -2.5),
            (0.4, -5.4),
            (0.9, -6.3),
            (-1.6, 2.5),
            (-0.1, -0.7),
            (-0.1, -2.8),
            (-0.5, -3.6),
            (-2.0, -0.2),
            (-1.4, -1.9),
            (-1.7, -3.0),
            (-1.6, -3.6),
            (-2.0, 0.0),
            (-2.1, -2.7),
            (-2.2, -4.7),
            (-1.7, -4.9),
            (-2.9, 2.0),
            (-2.3, 0.7),
            (-2.7, -2.3),
            (-2.7, -3.9),
        ]
    )
    / 1000.0
)
"""Where MediaPipe's 21 landmarks lie relative to the joint centres of this hand, meters, as (x, y): in H for the
wrist, thumb CMC and MCPs, in the frame of the phalanx that ends at the joint for the others. Fitted by least
squares to MediaPipe (VIDEO mode) on open-handed frames of 12 seeds x 2 stages over examples/tabletop.png; with the
hand closed MediaPipe mostly guesses the hidden thumb and index, so those frames were left out."""
_OFFSETS = np.concatenate([LANDMARK_OFFSETS, np.zeros((21, 1))], axis=1)


@dataclass(frozen=True)
class HandGeometry:
    """The hand at T frames, camera frame (OpenCV), meters."""

    keypoints: np.ndarray
    """(T, 21, 3) joint centres, MediaPipe order."""
    phalanges: np.ndarray
    """(T, 5, 3, 2, 3) capsule axis start and end per finger and phalanx."""
    volar: np.ndarray
    """(T, 5, 3, 3) unit flexion-side (pad) direction per phalanx; the nail is on the opposite side."""
    palm: np.ndarray
    """(T, 8, 3) palm outline (PALM_OUTLINE) at the palm's mid-plane."""
    palm_normal: np.ndarray
    """(T, 3) unit volar normal of the palm."""
    web: np.ndarray
    """(T, 3, 3) thumb-index web triangle: thumb CMC, thumb MCP, WEB_ANCHOR."""
    thenar: np.ndarray
    """(T, 2, 3) thenar capsule axis (radius THENAR_RADIUS)."""
    forearm: np.ndarray
    """(T, 2, 2, 3) forearm capsule axis start and end: bare wrist, sleeve (sizes in FOREARM); flat along
    palm_normal."""


def _rest_frame(finger: Finger) -> Rotation:
    y, z = (np.asarray(v, dtype=float) for v in finger.rest)
    y = y / np.linalg.norm(y)
    z = z - np.dot(z, y) * y
    z = z / np.linalg.norm(z)
    return Rotation.from_matrix(np.stack([np.cross(y, z), y, z], axis=1))


_REST = tuple(_rest_frame(f) for f in FINGERS)


def finger_chains(closure: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint points (T, 5, 4, 3) and phalanx frames (T, 5, 3, 3, 3) in H for closures (T,) in 0 (open)..1 (pinch)."""
    c = np.asarray(closure, dtype=float)[:, None]
    points = np.empty((len(c), 5, 4, 3))
    frames = np.empty((len(c), 5, 3, 3, 3))
    for i, finger in enumerate(FINGERS):
        angles = np.asarray(finger.open_angles) + c * (np.asarray(finger.closed_angles) - finger.open_angles)
        # Spread turns the finger toward the thumb for positive angles, i.e. about -z.
        frame = _REST[i] * Rotation.from_euler("ZX", np.stack([-angles[:, 0], angles[:, 1]], axis=1))
        point = np.broadcast_to(np.asarray(finger.base, dtype=float), (len(c), 3))
        points[:, i, 0] = point
        for j, length in enumerate(finger.lengths):
            if j:
                frame = frame * Rotation.from_euler("X", angles[:, j + 1, None])
            matrix = frame.as_matrix()
            point = point + length * matrix[:, :, 1]
            points[:, i, j + 1] = point
            frames[:, i, j] = matrix
    return points, frames


def pose_hand(position: np.ndarray, quaternion_wxyz: np.ndarray, closure: np.ndarray) -> HandGeometry:
    """Place the hand: wrist positions (T, 3) in the camera frame, H-to-camera rotations (T, 4) wxyz, closures (T,)."""
    rotation = Rotation.from_quat(np.asarray(quaternion_wxyz, dtype=float), scalar_first=True).as_matrix()
    position = np.asarray(position, dtype=float)
    points, frames = finger_chains(closure)
    joints = np.concatenate([np.zeros((len(position), 1, 3)), points.reshape(len(position), 20, 3)], axis=1)
    # Offsets of the palm's landmarks (wrist, CMC, MCPs) are fixed in H; the others turn with their phalanx.
    moved = np.broadcast_to(_OFFSETS, joints.shape).copy()
    for j in range(1, 4):
        index = 1 + 4 * np.arange(5) + j
        moved[:, index] = np.einsum("tfij,fj->tfi", frames[:, :, j - 1], _OFFSETS[index])
    keypoints = joints + moved

    def to_cam(p: np.ndarray) -> np.ndarray:
        return np.einsum("tij,t...j->t...i", rotation, p) + position.reshape(-1, *([1] * (p.ndim - 2)), 3)

    def to_cam_dir(v: np.ndarray) -> np.ndarray:
        return np.einsum("tij,t...j->t...i", rotation, v)

    t = len(position)
    ends = np.stack([points[:, :, :3], points[:, :, 1:]], axis=3)
    direction = frames[..., 1]
    ends[:, :, 2, 1] += direction[:, :, 2] * (TIP_INSET - np.array([f.radii[2] for f in FINGERS]))[None, :, None]
    forearm_dir = np.array([0.0, -np.cos(FOREARM_EXTENSION), np.sin(FOREARM_EXTENSION)])
    forearm = np.array([[start * forearm_dir, end * forearm_dir] for start, end, _, _ in FOREARM])
    palm = np.concatenate([PALM_OUTLINE, np.zeros((len(PALM_OUTLINE), 1))], axis=1)
    web = np.concatenate([points[:, 0, :2], np.broadcast_to(WEB_ANCHOR, (t, 1, 3))], axis=1)
    return HandGeometry(
        keypoints=to_cam(keypoints),
        phalanges=to_cam(ends),
        volar=to_cam_dir(frames[..., 2]),
        palm=to_cam(np.broadcast_to(palm, (t, *palm.shape))),
        palm_normal=rotation[:, :, 2],
        web=to_cam(web),
        thenar=to_cam(
            np.stack(
                [
                    np.broadcast_to(THENAR_BASE, (t, 3)),
                    points[:, 0, 0] + THENAR_REACH * (points[:, 0, 1] - points[:, 0, 0]),
                ],
                axis=1,
            )
        ),
        forearm=to_cam(np.broadcast_to(forearm, (t, *forearm.shape))),
    )
