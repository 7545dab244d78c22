"""The articulated hand (hand_skeleton) fitted to every tracked frame's 21 2D keypoints.

Per frame the unknowns are the hand's rotation (a rotation vector, H to camera), the wrist keypoint's position in
the camera frame (meters) and the 16 joint angles (within hand_skeleton.LOWER..UPPER); the hand's size is one per
video (`hand_length_m`). From 2D keypoints alone a perspective image cannot tell a larger hand farther away from a
smaller one nearer, so that size comes from the population prior, or from a depth map (depth_fit), and the fit's
depth is the hand's size in the image against its known size, read from all 21 keypoints at once.

    fit_hand
      1. start every frame from the rigid palm's pose (IPPE on the five palm keypoints; of the two poses a planar
         palm allows, the one nearer the rotation MediaPipe's 3D landmarks show) and a relaxed hand
      2. solve all frames in one scipy.optimize.least_squares problem: reprojection residuals in units of the
         hand's size in the image, a robust loss (ROBUST_SCALE) so that one misplaced landmark cannot tilt the
         hand, and a weak pull toward the relaxed pose; frames share no unknowns, so the Jacobian is block-diagonal
         and finite differences cost one residual evaluation per unknown of one frame
      3. warm starts: a frame that fits poorly is solved again from its neighbours' solutions (a forward and a
         backward pass over the video) and from the palm's other pose, keeping the best
      4. a frame is measured when the model explains its keypoints (MEASURED_MAX_RESIDUAL)

Camera frame: OpenCV axes, meters. Residuals and the hand's image size are in pixels of the track's frames.
"""

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from services.extractor import hand_skeleton as skeleton
from shared.geometry import palm_frame

PALM = [0, 5, 9, 13, 17]
"""Wrist and the index, middle, ring and little finger MCP joints: the rigid palm (MediaPipe order)."""
POSE = 6
"""Unknowns of a frame before its joint angles: rotation vector (3), wrist position (3)."""
UNKNOWNS = POSE + skeleton.ANGLES
LOSS = "cauchy"
"""A redescending loss: a landmark far off (MediaPipe's wrist on a hand it was not trained on, a finger behind an
object) stops pulling on the hand at all, where soft-L1 and Huber keep pulling with a constant force."""
ROBUST_SCALE = 0.03
"""Residual (in hand lengths in the image) where the loss turns from quadratic to logarithmic: about 2-4 px on a
hand 80-130 px long, MediaPipe's own keypoint noise on a well-seen hand."""
KEYPOINT_WEIGHTS = np.r_[0.25, 0.25, np.ones(19)]
"""Weights of the keypoints' residuals: the wrist and the thumb's CMC mark no visible joint (the wrist's centre
under the skin, a joint deep in the thenar eminence), and MediaPipe places them least consistently from one hand
to another (its wrist sat 4 px from the stub's and 13 px toward the fingers on another renderer's hand, issue
10). At full weight a wrist that far off tilts the fitted palm by 10 degrees; at a quarter it is one keypoint
among 21 that the fingers' and knuckles' keypoints can outvote."""
PRIOR_WEIGHT = 0.01
"""Pull toward the relaxed pose, hand lengths of image residual per radian: a tie-breaker where the keypoints do
not decide (a finger pointing at the camera), far below what any landmark's residual weighs."""
MEASURED_MAX_RESIDUAL = 0.06
"""A frame whose RMS reprojection residual is above this many hand lengths in the image (5-8 px on the planner's
frames) is not explained by one hand and is left to temporal completion."""
WARM_START_RESIDUAL = 0.03
"""Frames fitted worse than this (hand lengths in the image) are solved again from other starting points."""
MAX_EVALUATIONS = 25
"""Residual evaluations per solve: the fit has converged to well under a pixel by then on the stub's videos."""
FD_STEP = 1e-6
"""Forward-difference step of the Jacobian, relative to an unknown's magnitude (at least 1: radians, meters)."""
MIN_DEPTH_M = 0.05
"""A fit that puts any keypoint nearer the camera than this is not a plausible hand."""


@dataclass(frozen=True)
class HandFit:
    keypoints: np.ndarray
    """(T, 21, 3) camera frame, meters; NaN where the hand was not tracked."""
    rotations: np.ndarray
    """(T, 3, 3) palm frame (shared.geometry.palm_frame) in the camera frame, midway between the fitted hand's
    and MediaPipe's 3D landmarks' (_midway); NaN where not tracked."""
    angles: np.ndarray
    """(T, ANGLES) joint angles, radians; NaN where not tracked."""
    residual: np.ndarray
    """(T,) RMS reprojection residual over the hand's length in the image (NaN where not tracked)."""
    residual_px: np.ndarray
    """(T,) RMS reprojection residual, pixels (NaN where not tracked)."""
    measured: np.ndarray
    """(T,) bool: tracked, explained by the model (MEASURED_MAX_RESIDUAL) and in front of the camera."""
    hand_length_m: float

    def scaled(self, factor: float) -> "HandFit":
        """The same fit for a hand `factor` times as large: every position scales about the camera centre, and
        the image, the angles and the residuals stay as they are."""
        return HandFit(
            self.keypoints * factor,
            self.rotations,
            self.angles,
            self.residual,
            self.residual_px,
            self.measured,
            self.hand_length_m * factor,
        )


@dataclass(frozen=True)
class _Frame:
    """One frame to fit: its keypoints (21, 2) in pixels, the intrinsics, the hand's size and side."""

    uv: np.ndarray
    k: np.ndarray
    hand_length_m: float
    left: bool
    image_length: float
    """The hand's length in the image at the starting pose, pixels: the residuals' unit."""

    def points(self, x: np.ndarray) -> np.ndarray:
        """(M, 21, 3) camera-frame keypoints for unknowns x (M, UNKNOWNS)."""
        local = skeleton.keypoints(x[:, POSE:], self.hand_length_m, self.left)
        return local @ Rotation.from_rotvec(x[:, :3]).as_matrix().transpose(0, 2, 1) + x[:, None, 3:6]

    def project(self, points: np.ndarray) -> np.ndarray:
        return points[..., :2] / np.maximum(points[..., 2:], 1e-3) * self.focal + self.centre

    @property
    def focal(self) -> np.ndarray:
        return np.diag(self.k)[:2]

    @property
    def centre(self) -> np.ndarray:
        return self.k[:2, 2]

    def rows(self, x: np.ndarray) -> np.ndarray:
        """(M, 42 + ANGLES) residuals of unknowns x (M, UNKNOWNS): reprojection errors over the hand's length in
        the image, then the weak pull toward the relaxed pose."""
        error = (self.project(self.points(x)) - self.uv) * (KEYPOINT_WEIGHTS[:, None] / self.image_length)
        return np.concatenate([error.reshape(len(x), -1), PRIOR_WEIGHT * (x[:, POSE:] - skeleton.REST)], axis=1)

    def residuals(self, x: np.ndarray) -> np.ndarray:
        return self.rows(x[None])[0]

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """(42 + ANGLES, UNKNOWNS) by forward differences, every unknown in one vectorised evaluation."""
        step = FD_STEP * np.maximum(1.0, np.abs(x))
        step = np.where(x + step > _UPPER, -step, step)
        shifted = np.repeat(x[None], UNKNOWNS + 1, axis=0)
        shifted[np.arange(UNKNOWNS), np.arange(UNKNOWNS)] += step
        rows = self.rows(shifted)
        return ((rows[:-1] - rows[-1]) / step[:, None]).T

    def rms_px(self, x: np.ndarray) -> float:
        """RMS reprojection residual of unknowns x (UNKNOWNS,), pixels."""
        return float(np.sqrt(np.mean(np.sum((self.project(self.points(x[None]))[0] - self.uv) ** 2, axis=-1))))

    def relative(self, x: np.ndarray) -> float:
        """RMS reprojection residual over the hand's length in the image at the solution's depth."""
        return self.rms_px(x) / float(_image_length(x[None], self.k, self.hand_length_m)[0])

    def solve(self, x0: np.ndarray) -> tuple[np.ndarray, float]:
        """The solution from x0 (UNKNOWNS,) and its robust cost (what least_squares minimises)."""
        start = np.clip(x0, _LOWER + 1e-9, _UPPER - 1e-9)
        result = least_squares(
            self.residuals,
            start,
            jac=self.jacobian,
            bounds=(_LOWER, _UPPER),
            loss=LOSS,
            f_scale=ROBUST_SCALE,
            x_scale="jac",
            method="trf",
            tr_solver="exact",
            xtol=1e-5,
            ftol=1e-5,
            max_nfev=MAX_EVALUATIONS,
        )
        return result.x, float(result.cost)


_LOWER = np.r_[np.full(POSE, -np.inf), skeleton.LOWER]
_UPPER = np.r_[np.full(POSE, np.inf), skeleton.UPPER]


def fit_hand(
    uv: np.ndarray,
    world: np.ndarray,
    detected: np.ndarray,
    k: np.ndarray,
    hand_length_m: float = skeleton.HAND_LENGTH_M,
    left: bool = False,
) -> HandFit:
    """Fit the hand to a track: keypoints uv (T, 21, 2) in pixels, MediaPipe's world landmarks (T, 21, 3) (only
    their rotation is used, to pick the palm's pose), `detected` (T,) bool, intrinsics k (3, 3)."""
    count = len(detected)
    out_points = np.full((count, 21, 3), np.nan)
    out_rotations = np.full((count, 3, 3), np.nan)
    out_angles = np.full((count, skeleton.ANGLES), np.nan)
    out_relative = np.full(count, np.nan)
    out_rms = np.full(count, np.nan)
    measured = np.zeros(count, bool)
    rest = skeleton.keypoints(skeleton.REST, hand_length_m, left)
    palm = palm_frame(rest)
    solutions: dict[int, tuple[np.ndarray, float]] = {}
    frames: dict[int, _Frame] = {}
    for i in np.flatnonzero(detected).tolist():
        starts = _palm_starts(rest, uv[i], world[i], k)
        frame = _Frame(
            np.ascontiguousarray(uv[i]),
            k,
            hand_length_m,
            left,
            float(_image_length(starts[0][None], k, hand_length_m)[0]),
        )
        frames[i] = frame
        # Warm start from the previous frame's solution. The first frame of a run, and a frame the warm start fits
        # poorly (the hand turned or moved fast, or the previous frame was wrong), start also from the whole relaxed
        # hand posed rigidly on all 21 keypoints, which one misplaced palm keypoint cannot tilt, and from both of
        # the palm's poses.
        solutions[i] = _best(
            frame, [solutions[i - 1][0]] if i - 1 in solutions else [_rigid_start(rest, uv[i], k), *starts]
        )
        if frame.relative(solutions[i][0]) > WARM_START_RESIDUAL:
            solutions[i] = _best(frame, [_rigid_start(rest, uv[i], k), *starts], solutions[i])
    for i in sorted(solutions, reverse=True):
        if i + 1 in solutions and frames[i].relative(solutions[i][0]) > WARM_START_RESIDUAL:
            solutions[i] = _best(frames[i], [solutions[i + 1][0]], solutions[i])
    for i, (x, _) in solutions.items():
        points = frames[i].points(x[None])[0]
        out_points[i] = points
        out_rotations[i] = _midway(
            Rotation.from_rotvec(x[:3]).as_matrix() @ palm, _mediapipe_turn(uv[i], world[i], k) @ palm_frame(world[i])
        )
        out_angles[i] = x[POSE:]
        out_rms[i] = frames[i].rms_px(x)
        out_relative[i] = frames[i].relative(x)
        measured[i] = out_relative[i] <= MEASURED_MAX_RESIDUAL and points[:, 2].min() > MIN_DEPTH_M
    return HandFit(out_points, out_rotations, out_angles, out_relative, out_rms, measured, hand_length_m)


def _best(
    frame: _Frame, starts: list[np.ndarray], incumbent: tuple[np.ndarray, float] | None = None
) -> tuple[np.ndarray, float]:
    """The lowest-cost solution from `starts`, or `incumbent` (solution, cost) when none beats it."""
    best = incumbent
    for start in starts:
        solved = frame.solve(start)
        if best is None or solved[1] < best[1]:
            best = solved
    assert best is not None
    return best


def _image_length(x: np.ndarray, k: np.ndarray, hand_length_m: float) -> np.ndarray:
    """(N,) the hand's length in the image at the wrist's depth, pixels, for unknowns x (N, UNKNOWNS)."""
    return float(np.mean(np.diag(k)[:2])) * hand_length_m / np.maximum(x[:, 5], MIN_DEPTH_M)


def _palm_starts(rest: np.ndarray, uv: np.ndarray, world: np.ndarray, k: np.ndarray) -> list[np.ndarray]:
    """Two starting points (UNKNOWNS,) for one frame: the relaxed hand with its rigid palm posed on the five
    palm keypoints by IPPE, first the pose nearer the rotation MediaPipe's 3D landmarks show, then the other."""
    model = np.ascontiguousarray(rest[PALM])
    palm_uv = np.ascontiguousarray(uv[PALM])
    _, rvecs, tvecs, _ = cv2.solvePnPGeneric(model, palm_uv, k, None, flags=cv2.SOLVEPNP_IPPE)
    seen = _mediapipe_turn(uv, world, k) @ _kabsch(model, world[PALM])
    turns = [np.linalg.norm(cv2.Rodrigues(cv2.Rodrigues(r)[0] @ seen.T)[0]) for r in rvecs]
    return [np.r_[rvecs[j].ravel(), tvecs[j].ravel(), skeleton.REST] for j in np.argsort(turns)]


def _rigid_start(rest: np.ndarray, uv: np.ndarray, k: np.ndarray) -> np.ndarray:
    """A starting point (UNKNOWNS,): the relaxed hand `rest` (21, 3) posed rigidly on all 21 keypoints by SQPnP
    (the global optimum of its reprojection error)."""
    _, rvec, tvec = cv2.solvePnP(rest, np.ascontiguousarray(uv), k, None, flags=cv2.SOLVEPNP_SQPNP)
    return np.r_[rvec.ravel(), tvec.ravel(), skeleton.REST]


def _midway(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation (3, 3) halfway between rotations a and b. The fitted palm's rotation suffers from the 2D
    keypoints' noise and biases, MediaPipe's from its squashed 3D palm; on the stub planner's videos their errors
    were largely independent (the first extractor's palm fit and MediaPipe: per frame, median 15.6 and 17.6
    degrees, halfway between them 11.6), so neither is preferred."""
    return Rotation.from_matrix(np.stack([a, b])).mean().as_matrix()


def _mediapipe_turn(uv: np.ndarray, world: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) of MediaPipe's world landmarks (21, 3) into the camera frame: SQPnP (the global optimum of
    the reprojection error) against the 2D keypoints (21, 2). Their axes are only roughly the camera's."""
    _, rvec, _ = cv2.solvePnP(world, uv, k, None, flags=cv2.SOLVEPNP_SQPNP)
    return cv2.Rodrigues(rvec)[0]


def _kabsch(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The rotation (3, 3) that best turns the centred `source` points (N, 3) onto the centred `target`."""
    u, _, vt = np.linalg.svd((target - target.mean(axis=0)).T @ (source - source.mean(axis=0)))
    return u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
