"""Forward kinematics of the mesh hand: joint angles -> the 21 MediaPipe keypoints and one frame per bone.

Each finger is a chain MCP (flexion and abduction) -> PIP (flexion) -> DIP (flexion); the thumb a chain CMC
(flexion across the palm and adduction) -> MCP -> IP. Flexion turns a bone about its own x axis, which moves its
tip toward its z axis: the palm side, so fingers bend only toward the palm. Angle limits are the normal active
ranges of the American Academy of Orthopaedic Surgeons (*Joint Motion: Method of Measuring and Recording*, 1965;
finger MCP 0-90, PIP 0-100, DIP 0-70 degrees; thumb MCP 0-50, IP 0-80), the CMC's from the same source's
abduction range (0-70) split between its two axes.

Frames and units: the hand frame of tests.mesh_hand.anatomy, meters; a bone frame has its origin at the bone's
proximal joint, y along the bone, x the flexion axis and z toward the palm side.
"""

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from tests.mesh_hand.anatomy import FINGER_SPLAY_DEG, THUMB_REST_DIRECTION, HandDimensions

FINGERS = ("index", "middle", "ring", "pinky")
FINGER_KEYPOINTS = {
    "index": (5, 6, 7, 8),
    "middle": (9, 10, 11, 12),
    "ring": (13, 14, 15, 16),
    "pinky": (17, 18, 19, 20),
}
"""MediaPipe's indices of each finger's MCP, PIP, DIP and tip."""
THUMB_KEYPOINTS = (1, 2, 3, 4)
"""CMC, MCP, IP and tip."""

FINGER_LIMITS_DEG = {"mcp": (0.0, 90.0), "abduction": (-15.0, 15.0), "pip": (0.0, 100.0), "dip": (0.0, 70.0)}
THUMB_LIMITS_DEG = {"cmc_flexion": (0.0, 45.0), "cmc_adduction": (-10.0, 25.0), "mcp": (0.0, 50.0), "ip": (0.0, 80.0)}
THUMB_FLEXION_DIRECTION = (-0.55, 0.10, 0.83)
"""Where the thumb's bones curl to in the hand frame (unnormalised): across the palm toward its centre."""


@dataclass(frozen=True)
class FingerAngles:
    """Degrees; see FINGER_LIMITS_DEG. Abduction is positive toward the thumb."""

    mcp: float
    abduction: float
    pip: float
    dip: float


@dataclass(frozen=True)
class ThumbAngles:
    """Degrees; see THUMB_LIMITS_DEG."""

    cmc_flexion: float
    cmc_adduction: float
    mcp: float
    ip: float


@dataclass(frozen=True)
class HandPose:
    fingers: dict[str, FingerAngles]
    thumb: ThumbAngles

    def blend(self, other: "HandPose", t: float) -> "HandPose":
        """The pose a fraction t (0..1) of the way from this one to `other`, joint by joint."""

        def mix(a: object, b: object) -> object:
            return type(a)(**{k: (1 - t) * getattr(a, k) + t * getattr(b, k) for k in vars(a)})

        return HandPose({n: mix(self.fingers[n], other.fingers[n]) for n in FINGERS}, mix(self.thumb, other.thumb))

    def check_limits(self) -> None:
        """Raise ValueError naming the first joint angle outside its anatomical range."""
        for name, limits, angles in [(n, FINGER_LIMITS_DEG, self.fingers[n]) for n in FINGERS] + [
            ("thumb", THUMB_LIMITS_DEG, self.thumb)
        ]:
            for joint, (low, high) in limits.items():
                value = getattr(angles, joint)
                if not low <= value <= high:
                    raise ValueError(f"{name} {joint} must lie in [{low}, {high}] degrees, got {value:.1f}")


@dataclass(frozen=True)
class HandState:
    """One posed hand in the hand frame."""

    keypoints: np.ndarray
    """(21, 3) MediaPipe order, meters."""
    bones: dict[str, np.ndarray] = field(default_factory=dict)
    """Bone name ("index1".."index3", ..., "thumb1".."thumb3") -> 4x4 bone frame."""


def _frame(rotation: np.ndarray, origin: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rotation, origin
    return m


def _rx(deg: float) -> np.ndarray:
    return Rotation.from_euler("x", deg, degrees=True).as_matrix()


def _rz(deg: float) -> np.ndarray:
    return Rotation.from_euler("z", deg, degrees=True).as_matrix()


def thumb_base() -> np.ndarray:
    """Rotation of the thumb's rest frame in the hand frame (columns x, y, z)."""
    y = np.array(THUMB_REST_DIRECTION) / np.linalg.norm(THUMB_REST_DIRECTION)
    z = np.array(THUMB_FLEXION_DIRECTION, dtype=float)
    z = z - z.dot(y) * y
    z /= np.linalg.norm(z)
    return np.stack([np.cross(y, z), y, z], axis=1)


def _chain(
    name: str,
    base: np.ndarray,
    origin: np.ndarray,
    turns: list[np.ndarray],
    lengths: tuple[float, float, float],
    keypoints: np.ndarray,
    indices: tuple[int, int, int, int],
    bones: dict[str, np.ndarray],
) -> None:
    rotation, point = base, origin
    keypoints[indices[0]] = point
    for k, (turn, length) in enumerate(zip(turns, lengths)):
        rotation = rotation @ turn
        bones[f"{name}{k + 1}"] = _frame(rotation, point)
        point = point + rotation[:, 1] * length
        keypoints[indices[k + 1]] = point


def pose_hand(dims: HandDimensions, pose: HandPose) -> HandState:
    """Keypoints and bone frames of `dims`' hand in `pose`, in the hand frame."""
    keypoints = np.zeros((21, 3))
    bones: dict[str, np.ndarray] = {}
    for name in FINGERS:
        a = pose.fingers[name]
        # A positive turn about z moves y toward -x: the pinky side of a right hand, so splay and abduction
        # (positive toward the thumb) turn the other way.
        _chain(
            name,
            _rz(-FINGER_SPLAY_DEG[name]),
            dims.knuckles[name],
            [_rz(-a.abduction) @ _rx(a.mcp), _rx(a.pip), _rx(a.dip)],
            dims.finger_bones[name],
            keypoints,
            FINGER_KEYPOINTS[name],
            bones,
        )
    t = pose.thumb
    _chain(
        "thumb",
        thumb_base(),
        dims.thumb_cmc,
        [_rz(t.cmc_adduction) @ _rx(t.cmc_flexion), _rx(t.mcp), _rx(t.ip)],
        dims.thumb_bones,
        keypoints,
        THUMB_KEYPOINTS,
        bones,
    )
    return HandState(keypoints, bones)
