"""Metric 3D lifting: the tracked hand's 21 keypoints in the camera frame (OpenCV axes, meters).

A monocular image fixes a hand's depth only through its size, and one person's hand has one size for the whole
video. MediaPipe's world landmarks carry a size too, but they squash the palm across the knuckles (on the stub
planner's hand, index-to-pinky knuckle spacing 3.1-5.4 cm per video against 5.8 cm) by a different amount in every
video, which biases the depth by 10-37 %. So the hand's size comes from an adult-population prior
(hand_skeleton.HAND_LENGTH_M) and its depth from the articulated hand fitted to all 21 2D keypoints of each frame
(hand_fit): the image decides where the hand is and how big it looks, the model how big it is. MediaPipe misjudges
how big the hand looks in single frames and short runs, which the fit reads as steps along the ray: each frame's
depth is the running median of its neighbours' (DEPTH_MEDIAN_HALF_WINDOW), after the closed stretches are levelled
(closure_levels).

Every displacement is measured from the first frame, whose own depth would carry MediaPipe's misjudgement of the
hand's size in that one frame into every frame after it: the frames of the video's start that have not yet moved
along the ray (START_S, STILL_SIZE) all take their median depth.

With a depth map of the first frame (the paper's MegaSaM depth, or a user's depth camera), the hand's pose and size
are fitted to the depth over the whole hand's area (depth_fit), and the whole video is scaled so that its start
lands where the depth map puts the first frame's wrist.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from services.extractor import hand_skeleton, smoothing
from services.extractor.closure_levels import Closures, closure_shifts
from services.extractor.depth_fit import SCALE_RANGE, DepthFit, DepthUnused, fit_depth
from services.extractor.hand_fit import HandFit, fit_hand
from services.extractor.keypoints import HandTrack
from shared.errors import InvalidInput
from shared.schemas.common import HandSide

START_S = 0.5
"""Seconds at the video's start whose measured frames, while the hand has not moved along the ray (STILL_SIZE), all
take their median depth: 8 frames at the planner's 16 fps. On the stub's videos the first frame's fitted log depth
lies a median 3.4% from its video's median (later frames 1.5%), and an exact start would halve the displacement
error (2.09 -> 1.17 cm: each frame's error less the video's median error). Chosen on the stub's videos, first for
the depth map's scale alone (first-frame-depth wrist error 2.38 cm with the first frame alone, 2.09 over 5 frames,
2.01 over 8, 2.13 over 12), then for every video (displacement 2.09 -> 1.81 cm, first-frame depth 1.90 -> 1.91,
position 2.79 -> 2.84; over 0.3, 0.75 and 1 s: 1.97, 1.88 and 1.86 cm; the first 9 measured frames instead, each of
the first 4 given the median of those of them that are still, 1.85, 1.88 and 2.77 cm; all 9, moving or not, 1.84,
1.87 and 2.79 cm)."""
STILL_SIZE = 0.03
"""Frames of START_S whose palm size in the image differs from the first frame's by more than this (in log) have
moved along the ray and keep their own depth: a hand that moves from the first frame on keeps its own first frame,
or shares it with the frames still within STILL_SIZE of it, whose median lies at most half of STILL_SIZE (in log
depth: 0.75 cm at 50 cm) from where the first frame was. The first frame is the reference, as the depth map is of
it; against the frames' median size instead (which a misjudged first frame does not move): displacement 1.79 cm,
position 2.88 cm; 0.05 instead of 0.03 against the median: 1.84 cm."""

DEPTH_MEDIAN_HALF_WINDOW = 4
"""Each measured frame's depth, once levelled, is the median of the measured frames' centred on it, up to this
many on either side: 9 frames, 0.56 s at the planner's 16 fps. The fit reads the depth from the hand's size in the
image, and MediaPipe misjudges that size in single frames and short runs: on the stub's videos the levelled depth
of 5% of the measured frames lies more than 12% from its video's median, of half of them within 2%, and its spread
within a video (5.7%) is three times what the truth's own projected keypoints give (1.9%). A median drops such
frames and passes a steady motion along the ray as it is, where a smoothing filter spreads them into their
neighbours (a centred Savitzky-Golay over the log depth, 5-17 frames: displacement 2.19 -> 2.19-2.33 cm). Chosen
on the stub's videos (MediaPipe's landmarks of one run; 2 to 12 a side with the ends held: displacement 2.19 ->
1.97-2.10 cm, first-frame depth 2.11 -> 1.90-1.99 cm, position 2.95 -> 2.79-3.00 cm, the longer windows lowering
the displacement and raising the position; 4 a side, centred: 2.07, 1.90 and 2.81 cm); the benchmark's figures on
both hands, before and after, are in docs/extractor-accuracy.md."""

PALM_PAIRS = ((0, 5), (0, 9), (0, 13), (0, 17), (5, 17))
"""Keypoint pairs of the rigid palm whose mean length measures a hand's size (wrist to knuckles, knuckle span)."""


@dataclass(frozen=True)
class LiftConfig:
    hand_length_m: float = hand_skeleton.HAND_LENGTH_M
    """The hand-size prior: wrist to middle fingertip, meters."""


@dataclass(frozen=True)
class LiftedHand:
    fit: HandFit
    """The articulated fit, at the size the video was lifted with (keypoints (T, 21, 3) in the camera frame,
    meters, and palm rotations; NaN where the hand was not tracked)."""
    depth: DepthFit | None
    """The first frame's depth fit, None without a usable depth map."""
    depth_unused: str | None = None
    """Why a depth map that was given was not used."""

    @property
    def keypoints(self) -> np.ndarray:
        return self.fit.keypoints

    @property
    def rotations(self) -> np.ndarray:
        return self.fit.rotations

    @property
    def measured(self) -> np.ndarray:
        return self.fit.measured

    @property
    def depth_used(self) -> bool:
        return self.depth is not None

    @property
    def palm_size_m(self) -> float:
        """Median palm size (PALM_PAIRS) of the measured frames, meters."""
        return float(np.median(palm_sizes(self.fit.keypoints[self.fit.measured])))


def camera_matrix(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def palm_sizes(points: np.ndarray) -> np.ndarray:
    """Mean palm length of keypoints (..., 21, D) over PALM_PAIRS (meters, or pixels for 2D keypoints)."""
    a, b = zip(*PALM_PAIRS)
    return np.linalg.norm(points[..., a, :] - points[..., b, :], axis=-1).mean(axis=-1)


def lift(
    track: HandTrack,
    k: np.ndarray,
    hand: HandSide,
    fps: float,
    depth_m: np.ndarray | None = None,
    config: LiftConfig = LiftConfig(),
    closures: Closures | None = None,
) -> LiftedHand:
    """Keypoints in the camera frame for a MediaPipe track of the `hand` hand at `fps`, intrinsics `k` (3x3, pixels
    of the track's frames) and optionally the first frame's depth (H, W) in meters, 0 where unknown; the closed
    stretches between `closures` are levelled to the open hand's depth (closure_levels), then every measured frame's
    depth is the median of its neighbours' (DEPTH_MEDIAN_HALF_WINDOW), and the still start's frames take their
    median (START_S)."""
    fit = fit_hand(track.uv, track.world, track.detected, k, config.hand_length_m, left=hand == "left")
    log_depth = np.log(np.where(fit.measured, fit.keypoints[:, 0, 2], np.nan))
    shifts = np.zeros(len(log_depth)) if closures is None else closure_shifts(log_depth, fit.measured, closures)
    levelled = log_depth + shifts
    medians = smoothing.running_median(levelled, fit.measured, DEPTH_MEDIAN_HALF_WINDOW)
    start = _still_start(fit.measured, track.uv, fps)
    if len(start):
        medians[start] = np.median(levelled[start])
    fit = fit.moved_along_rays(np.exp(shifts + np.where(fit.measured, medians - levelled, 0.0)))
    if depth_m is None:
        return LiftedHand(fit, None)
    if not fit.measured[0]:
        return LiftedHand(fit, None, "the hand model did not explain the first frame's keypoints")
    depth = fit_depth(fit.keypoints[0], track.uv[0], fit.hand_length_m, depth_m, k)
    if isinstance(depth, DepthUnused):
        return LiftedHand(fit, None, depth.reason)
    scale = depth.wrist[2] / fit.keypoints[0, 0, 2]
    return LiftedHand(fit.scaled(float(np.clip(scale, *SCALE_RANGE))), depth)


def _still_start(measured: np.ndarray, uv: np.ndarray, fps: float) -> np.ndarray:
    """Frames (indices) of the video's start that have not yet moved along the ray: the measured frames of the first
    START_S whose palm looks as large in the image (uv (T, 21, 2), pixels) as in the first of them, within
    STILL_SIZE."""
    rows = np.flatnonzero(measured[: max(1, round(START_S * fps))])
    if not len(rows):
        return rows
    sizes = palm_sizes(uv[rows])
    return rows[np.abs(np.log(sizes / sizes[0])) <= STILL_SIZE]


def decode_depth_png(data: bytes, shape: tuple[int, int]) -> np.ndarray:
    """A 16-bit PNG depth map in millimetres (0 = unknown) as meters, checked against the frame size (H, W)."""
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InvalidInput("the depth map is not a readable PNG")
    if image.dtype != np.uint16 or image.ndim != 2:
        raise InvalidInput(
            f"the depth map must be a 16-bit single-channel PNG in millimetres, got {image.dtype} "
            f"with {1 if image.ndim == 2 else image.shape[2]} channel(s)"
        )
    if image.shape != shape:
        raise InvalidInput(f"the depth map is {image.shape[1]}x{image.shape[0]} but the video is {shape[1]}x{shape[0]}")
    return image.astype(np.float64) / 1000.0
