"""Camera motion relative to the first frame, from background features with the hand masked out (OpenCV).

Two steps, so that one video's tracking serves any intrinsics:
1. track_background: frames analysed at ANALYSIS_WIDTH pixels wide; corners found outside the hand mask in an
   anchor frame (first frame 0) are tracked frame to frame with pyramidal Lucas-Kanade and a forward-backward
   check; when too few survive, the previous frame becomes the new anchor. Also the camera-motion score.
2. camera_poses: each frame's correspondences with its anchor give the camera's rotation (and translation
   direction) by RANSAC on the essential matrix, or by a rotation-only fit when the background barely moves or
   moves as a pure rotation would move it; rotations compose across anchors. A frame whose background gives no
   usable geometry (a still or textureless scene, too few features, points the essential matrix cannot be solved
   for) is taken as not moving relative to its anchor and counted in `degenerate_frames`; never an exception.

Conventions: `rotations[t]` is R_{0<-t}, the rotation taking camera-t coordinates to C0 (p_C0 = R p_Ct + t);
`translation_directions[t]` is the unit direction of the camera-t centre as seen from its anchor, in C0, or zero
when no translation was detected. The translation's length is not observable from one camera without per-frame
depth, so the extractor rotates poses into C0 and flags a translating camera by its score.

The camera-motion score is the paper's data filter: mean Farneback flow magnitude over frames resized to 256x256,
sampled at 4 fps, here over background pixels only (pixels of the 256x256 frame per 1/4 s).
"""

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

ANALYSIS_WIDTH = 320
"""Width of the frames features are tracked in, pixels (the planner's 832 / 2.6: LK stays sub-pixel there, at a
seventh of the pixels)."""
MAX_CORNERS, MIN_TRACKS = 150, 24
LK_WINDOW, LK_LEVELS = (11, 11), 2
STATIC_FLOW_PX = 0.25
"""Median background motion (analysis pixels) below which the camera is taken as still."""
ROTATION_ONLY_PX = 0.5
"""Rotation-only fit residual (analysis pixels, median) below which there is no visible translation."""
SCORE_SIZE, SCORE_FPS = 256, 4.0
SCORE_THRESHOLD = 1.0
"""Flow score (256x256 pixels per 1/4 s) above which a plan is flagged. The paper drops the 30% of training clips
with the most flow and gives no number; 1 px per 1/4 s at 256 px is a camera turning about 1 degree per second
with a 60 degree field of view, far more than the drift of a fine-tuned LVP video and less than a hand-held pan."""


@dataclass(frozen=True)
class BackgroundTracks:
    """Background correspondences of every frame with its anchor frame, at the analysis size. They do not
    depend on the intrinsics, so one video's tracks serve any intrinsics (camera_poses)."""

    anchors: np.ndarray
    """(T,) int: frame t's correspondences are with frame anchors[t] (< t; frame 0 has none)."""
    pairs: list[tuple[np.ndarray, np.ndarray]]
    """Per frame: (N, 2) points in the anchor frame and (N, 2) the same points in frame t, analysis pixels; empty
    when fewer than MIN_TRACKS survived."""
    scale: float
    """Analysis size over the full frame's size."""
    score: float
    """Mean Farneback flow magnitude, 256x256 pixels per 1/4 s, hand masked."""


@dataclass(frozen=True)
class CameraMotionResult:
    rotations: np.ndarray
    """(T, 3, 3) R_{0<-t}."""
    translation_directions: np.ndarray
    """(T, 3) unit vectors in C0, or zeros."""
    score: float
    """Mean Farneback flow magnitude, 256x256 pixels per 1/4 s, hand masked."""
    threshold: float
    flagged: bool
    degenerate_frames: int
    """Frames (after the first) without usable background geometry, taken as not moving."""

    def quaternions_wxyz(self) -> np.ndarray:
        return Rotation.from_matrix(self.rotations).as_quat(scalar_first=True)


def hand_masks(keypoints_uv: np.ndarray, shape: tuple[int, int], scale: float) -> np.ndarray:
    """(T, h, w) uint8 masks, 255 on the background, 0 over the hand and its forearm.

    keypoints_uv: (T, 21, 2) pixels of the full frame, NaN where undetected (then the last known hand is masked:
    the hand has not gone far). `shape` is the (h, w) of the masks, `scale` their size over the full frame's.
    """
    masks = np.full((len(keypoints_uv), *shape), 255, np.uint8)
    last = None
    diagonal = float(np.hypot(*shape))
    for t, uv in enumerate(keypoints_uv):
        if np.isfinite(uv).all():
            last = uv * scale
        if last is None:
            continue
        size = float(np.linalg.norm(last[9] - last[0]))
        margin = max(4, int(0.35 * size))
        hull = cv2.convexHull(np.round(last).astype(np.int32))
        cv2.fillConvexPoly(masks[t], hull, 0)
        cv2.polylines(masks[t], [hull], True, 0, thickness=2 * margin)
        # The forearm leaves the wrist away from the fingers and runs out of the frame.
        away = last[0] - last[9]
        end = last[0] + away / max(np.linalg.norm(away), 1e-6) * diagonal
        cv2.line(
            masks[t],
            tuple(np.round(last[0]).astype(int)),
            tuple(np.round(end).astype(int)),
            0,
            thickness=max(2 * margin, int(0.9 * size)),
        )
    return masks


def track_background(frames: np.ndarray, keypoints_uv: np.ndarray, fps: float) -> BackgroundTracks:
    """Background tracks and the flow score of RGB frames (T, H, W, 3) at `fps`, with the hand (keypoints_uv,
    (T, 21, 2) pixels, NaN where undetected) masked out."""
    height, width = frames.shape[1:3]
    scale = ANALYSIS_WIDTH / width
    size = (ANALYSIS_WIDTH, round(height * scale))
    gray = np.stack(
        [cv2.resize(cv2.cvtColor(f, cv2.COLOR_RGB2GRAY), size, interpolation=cv2.INTER_AREA) for f in frames]
    )
    masks = hand_masks(keypoints_uv, (size[1], size[0]), scale)
    anchors = np.zeros(len(gray), int)
    empty = (np.empty((0, 2), np.float32), np.empty((0, 2), np.float32))
    pairs = [empty]
    anchor, points0 = 0, _corners(gray[0], masks[0])
    points = points0
    for t in range(1, len(gray)):
        if len(points0) >= MIN_TRACKS:
            points0, points = _track(gray[t - 1], gray[t], points0, points)
        if len(points0) < MIN_TRACKS:
            anchor, points0 = t - 1, _corners(gray[t - 1], masks[t - 1])
            points0, points = _track(gray[t - 1], gray[t], points0, points0)
        anchors[t] = anchor
        pairs.append((points0, points) if len(points0) >= MIN_TRACKS else empty)
    return BackgroundTracks(anchors, pairs, scale, flow_score(gray, masks, fps))


def camera_poses(tracks: BackgroundTracks, k: np.ndarray) -> CameraMotionResult:
    """Camera rotation (and translation direction) of every frame relative to frame 0, for intrinsics `k` (3x3,
    pixels of the full frame)."""
    s = tracks.scale
    k_small = k.copy()
    k_small[:2, :2] *= s
    # Pixel centres: u_small = (u + 0.5) * s - 0.5, as cv2.resize maps them.
    k_small[:2, 2] = (k[:2, 2] + 0.5) * s - 0.5
    count = len(tracks.anchors)
    rotations = np.repeat(np.eye(3)[None], count, axis=0)
    directions = np.zeros((count, 3))
    degenerate = 0
    for t in range(1, count):
        points0, points = tracks.pairs[t]
        if len(points0) == 0:
            rotations[t] = rotations[t - 1]
            degenerate += 1
            continue
        anchor_rotation = rotations[tracks.anchors[t]]
        pose = _relative_pose(points0, points, k_small)
        if pose is None:
            rotations[t] = anchor_rotation
            degenerate += 1
            continue
        relative, direction = pose
        # relative is R_{t<-anchor}; the camera-t axes in C0 are R_{0<-anchor} R_{anchor<-t}.
        rotations[t] = anchor_rotation @ relative.T
        directions[t] = anchor_rotation @ direction
    return CameraMotionResult(
        rotations, directions, tracks.score, SCORE_THRESHOLD, tracks.score > SCORE_THRESHOLD, degenerate
    )


def _corners(gray: np.ndarray, mask: np.ndarray) -> np.ndarray:
    found = cv2.goodFeaturesToTrack(gray, MAX_CORNERS, 0.01, 6, mask=mask, blockSize=5)
    return np.empty((0, 2), np.float32) if found is None else found.reshape(-1, 2)


def _track(
    previous: np.ndarray, current: np.ndarray, anchor_points: np.ndarray, points: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Track `points` from the `previous` frame into the `current` one; keep the pairs (anchor point, new point)
    that pass the forward-backward check (0.5 px)."""
    if len(points) == 0:
        return anchor_points, points
    forward, ok, _ = cv2.calcOpticalFlowPyrLK(previous, current, points, None, winSize=LK_WINDOW, maxLevel=LK_LEVELS)
    backward, ok_back, _ = cv2.calcOpticalFlowPyrLK(
        current, previous, forward, None, winSize=LK_WINDOW, maxLevel=LK_LEVELS
    )
    good = (ok.ravel() == 1) & (ok_back.ravel() == 1) & (np.linalg.norm(backward - points, axis=1) < 0.5)
    return anchor_points[good], forward[good]


def _relative_pose(points0: np.ndarray, points: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """R_{t<-anchor} and the unit translation direction of camera t in the anchor's frame (zero if none); None
    when the points do not determine a pose."""
    flow = np.linalg.norm(points - points0, axis=1)
    if np.median(flow) < STATIC_FLOW_PX:
        return np.eye(3), np.zeros(3)
    rotation, residual_px = _rotation_only(points0, points, k)
    if residual_px < ROTATION_ONLY_PX:
        return rotation, np.zeros(3)
    try:
        essential, inliers = cv2.findEssentialMat(points0, points, k, cv2.RANSAC, 0.999, 0.3)
        if essential is None or essential.shape != (3, 3):
            return rotation, np.zeros(3)
        count, r, t, _ = cv2.recoverPose(essential, points0, points, k, mask=inliers)
    except cv2.error:
        # OpenCV's five-point solver asserts on degenerate configurations (collinear or coincident points, a
        # planar scene seen without parallax): nothing here determines a pose.
        return None
    if count == 0:
        return None
    # recoverPose gives x_t = R x_anchor + t: the camera-t centre in the anchor frame is -R^T t.
    centre = -r.T @ t.ravel()
    return r, centre / np.linalg.norm(centre)


def _rotation_only(points0: np.ndarray, points: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, float]:
    """Best rotation R_{t<-anchor} mapping the anchor's bearings onto frame t's, fitted twice with the worst
    tracks (moving objects, the hand's shadow) dropped; and its median residual in pixels."""
    k_inv = np.linalg.inv(k)
    b0 = _bearings(points0, k_inv)
    b1 = _bearings(points, k_inv)
    keep = np.ones(len(b0), bool)
    for _ in range(2):
        rotation, _ = Rotation.align_vectors(b1[keep], b0[keep])
        error = np.linalg.norm(np.cross(rotation.apply(b0), b1), axis=1) * k[0, 0]
        keep = error <= max(3.0 * np.median(error), 0.5)
    return rotation.as_matrix(), float(np.median(error[keep]))


def _bearings(points: np.ndarray, k_inv: np.ndarray) -> np.ndarray:
    rays = np.c_[points, np.ones(len(points))] @ k_inv.T
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def flow_score(gray: np.ndarray, masks: np.ndarray, fps: float) -> float:
    """Mean Farneback flow magnitude over background pixels of frames resized to 256x256 and sampled at 4 fps."""
    step = max(1, round(fps / SCORE_FPS))
    picked = range(0, len(gray), step)
    small = [cv2.resize(gray[i], (SCORE_SIZE, SCORE_SIZE), interpolation=cv2.INTER_AREA) for i in picked]
    background = [cv2.resize(masks[i], (SCORE_SIZE, SCORE_SIZE), interpolation=cv2.INTER_NEAREST) > 0 for i in picked]
    magnitudes = []
    for a, b, keep_a, keep_b in zip(small, small[1:], background, background[1:]):
        flow = cv2.calcOpticalFlowFarneback(a, b, None, 0.5, 3, 9, 2, 5, 1.1, 0)
        keep = keep_a & keep_b
        if keep.any():
            magnitudes.append(float(np.linalg.norm(flow, axis=2)[keep].mean()))
    return float(np.mean(magnitudes)) if magnitudes else 0.0
