"""Metric 3D lifting: the tracked hand's 21 keypoints in the camera frame (OpenCV axes, meters).

A monocular image fixes a hand's depth only through its size, and one person's hand has one size for the whole
video. MediaPipe's world landmarks carry a size too, but they squash the palm across the knuckles (on the stub
planner's hand, index-to-pinky knuckle spacing 3.1-5.4 cm per video against 5.8 cm) by a different amount in every
video, which biases the depth by 10-37 %. So the hand's size comes from an adult-population prior instead:
1. the rigid palm (wrist and the four finger MCP joints, PALM) is a fixed planar model, PALM_MODEL_M,
   scaled to `LiftConfig.palm_size_m` when given;
2. each frame poses that model against its five 2D keypoints: a near-planar palm allows two poses that project
   alike (IPPE gives both), and the one nearer the rotation MediaPipe's 3D landmarks show is kept, then refined by
   Levenberg-Marquardt on the reprojection error;
3. the other keypoints keep MediaPipe's 3D shape around the palm (rotated onto the posed palm), each put on its
   own pixel's ray at that depth; the image decides where the hand is and how big it looks;
4. frames whose palm fits far worse than the video's usual fit (OUTLIER_FACTOR) are flagged: MediaPipe's keypoints
   there do not describe one rigid palm, so the smoothing fills them in.

With a depth map of the first frame (the paper's MegaSaM depth, or a user's depth camera), the scale is corrected
as in the paper: the depth D(u, v) under the hand's keypoints, plus how far each joint centre lies beneath the skin
that D sees, against the lifted depth of those joints, gives one factor for the whole video.
"""

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from services.extractor.keypoints import HandTrack
from shared.errors import InvalidInput
from shared.geometry import palm_frame

PALM = [0, 5, 9, 13, 17]
"""Wrist and the index, middle, ring and pinky MCP joints: the rigid palm (MediaPipe order; a list, so that it
indexes arrays' keypoint axis)."""
HAND_BREADTH_M = 0.080
"""Adult hand breadth across the metacarpal heads, meters: the mean of the men's (85 mm) and women's (75 mm)
medians of British adults aged 19-65 (S. Pheasant, Bodyspace: Anthropometry, Ergonomics and the Design of Work,
table "hand breadth"; tabulated in the City University of Hong Kong's online anthropometry, dimension 29)."""
KNUCKLE_INSET_M = 0.010
"""How far the index and pinky MCP joint centres lie inside the hand's outline at the knuckles (about half a finger's
width, 2 cm at the index, 1.8 cm at the pinky): the joint-centre spacing is the breadth less twice this."""
PALM_LENGTH_M = 0.101
"""Adult palm length, distal wrist crease to the middle finger's proximal crease, meters: the mean of the men's
(107 mm) and women's (95 mm) medians of British adults in the same source (its table "palm length")."""
MCP_TO_CREASE_M = 0.010
"""The middle finger's MCP joint centre lies about this far proximal of the finger's proximal crease, meters (an
estimate from hand anatomy, not a survey figure)."""
MCP_RECESSION_M = (0.002, 0.0, 0.005, 0.013)
"""How much nearer the wrist than the middle MCP the index, middle, ring and pinky MCPs lie, meters: the knuckle
line slopes toward the little finger, whose metacarpal is the shortest (an estimate from hand anatomy, not a
survey figure)."""


def _palm_model() -> np.ndarray:
    """PALM_MODEL_M: the five palm keypoints (5, 3) in a hand frame (x radial, y distal, z = 0), meters; the MCPs
    evenly spaced across the knuckles, centred on the wrist."""
    spacing = (HAND_BREADTH_M - 2 * KNUCKLE_INSET_M) / 3
    length = PALM_LENGTH_M - MCP_TO_CREASE_M
    x = spacing * np.array([1.5, 0.5, -0.5, -1.5])
    y = length - np.array(MCP_RECESSION_M)
    return np.concatenate([np.zeros((1, 3)), np.stack([x, y, np.zeros(4)], axis=1)])


PALM_MODEL_M = _palm_model()
"""The adult palm model (see _palm_model): wrist, index, middle, ring, pinky MCP, meters."""
PALM_PAIRS = ((0, 5), (0, 9), (0, 13), (0, 17), (5, 17))
"""Keypoint pairs of the rigid palm whose mean length measures a hand's size (wrist to knuckles, knuckle span)."""
OUTLIER_FACTOR = 3.0
"""A frame whose palm reprojection error is above this many times the video's median (and above OUTLIER_MIN_PX)
is flagged: a rigid palm cannot explain its keypoints."""
OUTLIER_MIN_PX = 3.0
"""Reprojection errors below this (pixels) are never outliers: MediaPipe's own keypoint noise is about that."""
JOINT_DEPTH_M = np.array([0.020] + [0.010, 0.009, 0.008, 0.006] + [0.011, 0.008, 0.007, 0.006] * 4)
"""How far each keypoint's joint centre lies behind the skin facing the camera, meters: half the thickness of
an adult wrist (4 cm), of the palm at the knuckles (2.2 cm) and of the finger segments (1.6 to 1.2 cm)."""
DEPTH_KEYPOINTS = (0, 5, 9, 13, 17, 6, 10, 14, 18)
"""Keypoints whose depth pixels correct the scale: the palm's and the proximal finger joints', which are seldom
covered by other fingers. Fingertips and the thumb often are."""
MIN_DEPTH_SAMPLES = 3


@dataclass(frozen=True)
class LiftConfig:
    palm_size_m: float | None = None
    """The hand-size prior: mean palm length over PALM_PAIRS, meters. None keeps PALM_MODEL_M's
    (palm_sizes of the model, about 8.3 cm)."""


@dataclass(frozen=True)
class LiftedHand:
    keypoints: np.ndarray
    """(T, 21, 3) camera frame, meters; NaN where the hand was not detected."""
    rotations: np.ndarray
    """(T, 3, 3) palm frame (shared.geometry.palm_frame) in the camera frame, NaN where undetected: midway
    between the posed palm model's and MediaPipe's (see _midway)."""
    reprojection_px: np.ndarray
    """(T,) RMS reprojection error of the palm model's fit, pixels (NaN where undetected)."""
    outliers: np.ndarray
    """(T,) bool, detected frames whose palm fit is an outlier (see OUTLIER_FACTOR)."""
    palm_size_m: float
    """The palm size the video was lifted with, meters, after any depth correction."""
    depth_scale: float
    """The factor the first frame's depth applied (1.0 without depth)."""

    @property
    def depth_used(self) -> bool:
        return self.depth_scale != 1.0


def camera_matrix(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def palm_sizes(points: np.ndarray) -> np.ndarray:
    """Mean palm length (meters) of keypoints (..., 21, 3) over PALM_PAIRS."""
    a, b = zip(*PALM_PAIRS)
    return np.linalg.norm(points[..., a, :] - points[..., b, :], axis=-1).mean(axis=-1)


def palm_model(palm_size_m: float | None = None) -> np.ndarray:
    """PALM_MODEL_M (5, 3), meters, scaled to a mean palm length of `palm_size_m` over PALM_PAIRS when given."""
    if palm_size_m is None:
        return PALM_MODEL_M.copy()
    full = np.zeros((21, 3))
    full[PALM] = PALM_MODEL_M
    return PALM_MODEL_M * (palm_size_m / float(palm_sizes(full)))


def lift(track: HandTrack, k: np.ndarray, depth_m: np.ndarray | None = None,
         config: LiftConfig = LiftConfig()) -> LiftedHand:
    """Keypoints in the camera frame for a MediaPipe track, intrinsics `k` (3x3, pixels of the track's frames)
    and optionally the first frame's depth (H, W) in meters, 0 where unknown."""
    keypoints = np.full((track.frames, 21, 3), np.nan)
    rotations = np.full((track.frames, 3, 3), np.nan)
    residual = np.full(track.frames, np.nan)
    model = palm_model(config.palm_size_m)
    found = np.flatnonzero(track.detected)
    rays = np.concatenate([track.uv, np.ones((track.frames, 21, 1))], axis=2) @ np.linalg.inv(k).T
    for i in found:
        seen = _mediapipe_turn(track.uv[i], track.world[i], k)
        palm, residual[i] = _pose_palm(model, track.uv[i], seen @ _kabsch(model, track.world[i, PALM]), k)
        keypoints[i] = _around_palm(track.world[i], palm, rays[i])
        rotations[i] = _midway(palm_frame(keypoints[i]), seen @ palm_frame(track.world[i]))
    outliers = track.detected & (residual > max(OUTLIER_MIN_PX, OUTLIER_FACTOR * float(np.nanmedian(residual))))
    factor = depth_scale(keypoints[0], track.uv[0], depth_m) if depth_m is not None and len(found) else 1.0
    keypoints *= factor
    size = factor * float(np.median(palm_sizes(keypoints[found]))) if len(found) else float("nan")
    return LiftedHand(keypoints, rotations, residual, outliers, size, factor)


def _pose_palm(model: np.ndarray, uv: np.ndarray, seen: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, float]:
    """The palm model (5, 3) posed in the camera frame to project onto the palm keypoints of `uv` (21, 2): of the
    two poses a planar palm allows, the one nearer the model-to-camera rotation `seen` (3, 3) that MediaPipe's 3D
    shows, refined; and the fit's RMS reprojection error (pixels)."""
    palm_uv = np.ascontiguousarray(uv[PALM])
    _, rvecs, tvecs, _ = cv2.solvePnPGeneric(model, palm_uv, k, None, flags=cv2.SOLVEPNP_IPPE)
    turns = [np.linalg.norm(cv2.Rodrigues(cv2.Rodrigues(r)[0] @ seen.T)[0]) for r in rvecs]
    best = int(np.argmin(turns))
    rvec, tvec = cv2.solvePnPRefineLM(model, palm_uv, k, None, rvecs[best].copy(), tvecs[best].copy())
    posed = model @ cv2.Rodrigues(rvec)[0].T + tvec.ravel()
    projected = posed[:, :2] / posed[:, 2:] * np.diag(k)[:2] + k[:2, 2]
    return posed, float(np.sqrt(np.mean(np.sum((projected - palm_uv) ** 2, axis=1))))


def _mediapipe_turn(uv: np.ndarray, world: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) of MediaPipe's world landmarks (21, 3) into the camera frame: SQPnP (the global optimum of
    the reprojection error) against the 2D keypoints (21, 2). Their axes are only roughly the camera's."""
    _, rvec, _ = cv2.solvePnP(world, uv, k, None, flags=cv2.SOLVEPNP_SQPNP)
    return cv2.Rodrigues(rvec)[0]


def _midway(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation (3, 3) halfway between rotations a and b. The posed palm model's rotation suffers from the 2D
    keypoints' noise, MediaPipe's from its squashed 3D palm; on the stub planner's videos their errors were largely
    independent (per frame, median 15.6 and 17.6 degrees, halfway between them 11.6), so neither is preferred."""
    return Rotation.from_matrix(np.stack([a, b])).mean().as_matrix()


def _kabsch(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The rotation (3, 3) that best turns the centred `source` points (N, 3) onto the centred `target`."""
    u, _, vt = np.linalg.svd((target - target.mean(axis=0)).T @ (source - source.mean(axis=0)))
    return u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt


def _around_palm(world: np.ndarray, palm: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """All 21 keypoints (meters, camera frame): the posed palm (5, 3) as it is, the others on their rays (21, 3, at
    unit depth) at the depth MediaPipe's shape (world (21, 3)) gives them once turned onto the posed palm and scaled
    to its size by the wrist-to-knuckle lengths (which MediaPipe gets right, unlike the knuckle spacing)."""
    palm_world = world[PALM]
    scale = _knuckle_reach(palm) / _knuckle_reach(palm_world)
    shaped = scale * (world - palm_world.mean(axis=0)) @ _kabsch(palm_world, palm).T + palm.mean(axis=0)
    keypoints = shaped[:, 2:] * rays
    keypoints[PALM] = palm
    return keypoints


def _knuckle_reach(palm: np.ndarray) -> float:
    """Mean wrist-to-MCP length of palm keypoints (5, 3) in PALM order, meters."""
    return float(np.linalg.norm(palm[1:] - palm[0], axis=1).mean())


def depth_scale(keypoints: np.ndarray, uv: np.ndarray, depth_m: np.ndarray) -> float:
    """Scale factor making the lifted first frame agree with its depth map: the median over DEPTH_KEYPOINTS of
    (D(u, v) + joint depth beneath the skin) / lifted depth. 1.0 when the hand was not found in that frame."""
    if not np.isfinite(keypoints).all():
        return 1.0
    height, width = depth_m.shape
    ratios = []
    for i in DEPTH_KEYPOINTS:
        u, v = np.round(uv[i]).astype(int)
        if not (0 <= u < width and 0 <= v < height):
            continue
        # The smallest valid depth around the pixel: the surface in front, not the table behind the hand's edge.
        patch = depth_m[max(v - 1, 0): v + 2, max(u - 1, 0): u + 2]
        valid = patch[patch > 0]
        if valid.size:
            ratios.append((float(valid.min()) + JOINT_DEPTH_M[i]) / keypoints[i, 2])
    if len(ratios) < MIN_DEPTH_SAMPLES:
        return 1.0
    return float(np.median(ratios))


def decode_depth_png(data: bytes, shape: tuple[int, int]) -> np.ndarray:
    """A 16-bit PNG depth map in millimetres (0 = unknown) as meters, checked against the frame size (H, W)."""
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InvalidInput("the depth map is not a readable PNG")
    if image.dtype != np.uint16 or image.ndim != 2:
        raise InvalidInput(f"the depth map must be a 16-bit single-channel PNG in millimetres, got {image.dtype} "
                           f"with {1 if image.ndim == 2 else image.shape[2]} channel(s)")
    if image.shape != shape:
        raise InvalidInput(f"the depth map is {image.shape[1]}x{image.shape[0]} but the video is "
                           f"{shape[1]}x{shape[0]}")
    return image.astype(np.float64) / 1000.0
