"""The articulated hand (hand_skeleton) fitted to every tracked frame's 21 2D keypoints.

Per frame the unknowns are the hand's rotation (a rotation vector, H to camera), the wrist keypoint's position in
the camera frame (meters) and the 16 joint angles (within hand_skeleton.LOWER..UPPER); the hand's size is one per
video (`hand_length_m`). From 2D keypoints alone a perspective image cannot tell a larger hand farther away from a
smaller one nearer, so that size comes from the population prior, or from a depth map (depth_fit), and the fit's
depth is the hand's size in the image against its known size, read from all 21 keypoints at once.

    fit_hand
      1. start every frame from the relaxed hand posed rigidly on all 21 keypoints (SQPnP) and from its rigid
         palm posed on the five palm keypoints (IPPE; of the two poses a planar palm allows, the one nearer the
         rotation MediaPipe's 3D landmarks show)
      2. solve all frames at once (_Frames.solve: Levenberg-Marquardt, vectorised over the frames, which share no
         unknowns): reprojection residuals in units of the hand's size in the image, a robust loss (ROBUST_SCALE)
         so that one misplaced landmark cannot tilt the hand, and a weak pull toward the relaxed pose; the
         Jacobian by forward differences, every unknown of every frame in one evaluation of the model
      3. warm starts: every frame is solved again from its neighbours' solutions (forward and backward) and from
         the palm's other pose, keeping the best
      4. a frame is measured when the model explains its keypoints (MEASURED_MAX_RESIDUAL)

Camera frame: OpenCV axes, meters. Residuals and the hand's image size are in pixels of the track's frames.
"""

from dataclasses import dataclass, replace

import cv2
import numpy as np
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
MAX_ITERATIONS = 10
"""Levenberg-Marquardt steps per solve at most: on the stub's videos 30 (and a tighter CONVERGED_GAIN) changed
the median residual by under 0.05 px and the wrist position by under 1 mm, at twice the time."""
INITIAL_DAMPING = 1e-3
"""Levenberg-Marquardt damping at the start, relative to the normal equations' diagonal (Marquardt's scaling,
which makes the steps independent of the unknowns' units)."""
MAX_DAMPING = 1e8
"""A frame whose damping grew this large finds no step that lowers its cost: it has converged."""
CONVERGED_GAIN = 1e-3
"""A step that lowers the cost by less than this share of it ends the frame's solve."""
FD_STEP = 1e-6
"""Forward-difference step of the Jacobian, relative to an unknown's magnitude (at least 1: radians, meters)."""
MIN_DEPTH_M = 0.05
"""A fit that puts any keypoint nearer the camera than this is not a plausible hand."""
MEDIAPIPE_TURN_WEIGHT = 0.3
"""How far the wrist rotation goes from the fitted palm's toward the rotation MediaPipe's 3D landmarks show. Their
errors are largely independent (the fitted palm's from the 2D keypoints' biases, MediaPipe's from its squashed 3D
palm), so each is weighted by the inverse of its error's variance, measured on the stub's videos (seeds 0-7,
median per frame: fitted 17.2 deg, MediaPipe 26.0 deg; 17.2^2 / (17.2^2 + 26.0^2) = 0.30). On those videos the
blend's error is 13.1 deg (halfway, the weight before: 16.0); the weight was chosen on the stub alone."""


@dataclass(frozen=True)
class HandFit:
    keypoints: np.ndarray
    """(T, 21, 3) camera frame, meters; NaN where the hand was not tracked."""
    rotations: np.ndarray
    """(T, 3, 3) palm frame (shared.geometry.palm_frame) in the camera frame, blended from the fitted hand's
    and MediaPipe's 3D landmarks' (MEDIAPIPE_TURN_WEIGHT); NaN where not tracked."""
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
        return replace(self, keypoints=self.keypoints * factor, hand_length_m=self.hand_length_m * factor)

    def moved_along_rays(self, factors: np.ndarray) -> "HandFit":
        """The same fit with each frame's keypoints scaled about the camera centre by its factor (T,): every
        frame keeps its image and moves along its rays, and the video's hand size stays (the factors undo a change
        of scale of the landmarks, not of the hand)."""
        return replace(self, keypoints=self.keypoints * factors[:, None, None])


@dataclass(frozen=True)
class _Frames:
    """Frames fitted together: their keypoints (B, 21, 2) in pixels, the intrinsics, the hand's size and side."""

    uv: np.ndarray
    k: np.ndarray
    hand_length_m: float
    left: bool
    image_length: np.ndarray
    """(B,) the hand's length in the image at each frame's starting pose, pixels: the residuals' unit."""

    def take(self, index: np.ndarray) -> "_Frames":
        return _Frames(self.uv[index], self.k, self.hand_length_m, self.left, self.image_length[index])

    def points(self, x: np.ndarray) -> np.ndarray:
        """(B, M, 21, 3) camera-frame keypoints for unknowns x (B, M, UNKNOWNS)."""
        local = skeleton.keypoints(x[..., POSE:], self.hand_length_m, self.left)
        turn = Rotation.from_rotvec(x[..., :3].reshape(-1, 3)).as_matrix().reshape(*x.shape[:-1], 3, 3)
        return local @ np.swapaxes(turn, -1, -2) + x[..., None, 3:6]

    def project(self, points: np.ndarray) -> np.ndarray:
        return points[..., :2] / np.maximum(points[..., 2:], 1e-3) * np.diag(self.k)[:2] + self.k[:2, 2]

    def rows(self, x: np.ndarray) -> np.ndarray:
        """(B, M, 42 + ANGLES) residuals of unknowns x (B, M, UNKNOWNS): reprojection errors over the hand's length
        in the image, then the weak pull toward the relaxed pose."""
        scale = KEYPOINT_WEIGHTS[:, None] / self.image_length[:, None, None, None]
        error = (self.project(self.points(x)) - self.uv[:, None]) * scale
        return np.concatenate([error.reshape(*x.shape[:2], -1), PRIOR_WEIGHT * (x[..., POSE:] - skeleton.REST)], -1)

    def linearise(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals (B, R) at unknowns x (B, UNKNOWNS) and their Jacobian (B, R, UNKNOWNS), the rotation's columns
        for a turn applied after the frame's rotation (the step _step takes). The pose's columns are exact (a turn
        and a shift of the posed keypoints through the pinhole's derivative), the joint angles' by forward
        differences, all of them in one vectorised evaluation of the hand."""
        count = len(x)
        angles = x[:, POSE:]
        step = FD_STEP * np.maximum(1.0, np.abs(angles))
        step = np.where(angles + step > skeleton.UPPER, -step, step)
        shifted = np.repeat(angles[:, None], skeleton.ANGLES + 1, axis=1)
        shifted[:, np.arange(skeleton.ANGLES), np.arange(skeleton.ANGLES)] += step
        turn = Rotation.from_rotvec(x[:, :3]).as_matrix()
        local = skeleton.keypoints(shifted, self.hand_length_m, self.left)
        points = local @ turn[:, None].swapaxes(-1, -2) + x[:, None, None, 3:6]
        uv = self.project(points)
        scale = (KEYPOINT_WEIGHTS[:, None] / self.image_length[:, None, None])[:, :, :, None]
        here, posed = uv[:, -1], points[:, -1]
        residual = np.concatenate(
            [((here - self.uv) * scale[..., 0]).reshape(count, -1), PRIOR_WEIGHT * (angles - skeleton.REST)], axis=1
        )
        jacobian = np.zeros((count, residual.shape[1], UNKNOWNS))
        # d(u, v)/dp of the pinhole at each posed keypoint (B, 21, 2, 3), in residual units.
        z = np.maximum(posed[..., 2], 1e-3)
        focal = np.diag(self.k)[:2]
        pinhole = np.zeros((count, 21, 2, 3))
        pinhole[..., 0, 0], pinhole[..., 1, 1] = focal[0] / z, focal[1] / z
        pinhole[..., :, 2] = -(here - self.k[:2, 2]) / z[..., None]
        pinhole *= scale
        arm = posed - x[:, None, 3:6]
        cross = np.zeros((count, 21, 3, 3))
        cross[..., 0, 1], cross[..., 0, 2], cross[..., 1, 2] = arm[..., 2], -arm[..., 1], arm[..., 0]
        cross[..., 1, 0], cross[..., 2, 0], cross[..., 2, 1] = -arm[..., 2], arm[..., 1], -arm[..., 0]
        reprojection = 2 * 21
        jacobian[:, :reprojection, :3] = (pinhole @ cross).reshape(count, reprojection, 3)
        jacobian[:, :reprojection, 3:6] = pinhole.reshape(count, reprojection, 3)
        finite = (uv[:, :-1] - here[:, None]) * scale[:, None, ..., 0] / step[:, :, None, None]
        jacobian[:, :reprojection, POSE:] = finite.reshape(count, skeleton.ANGLES, reprojection).swapaxes(1, 2)
        jacobian[:, reprojection:, POSE:] = PRIOR_WEIGHT * np.eye(skeleton.ANGLES)
        return residual, jacobian

    def rms_px(self, x: np.ndarray) -> np.ndarray:
        """(B,) RMS reprojection residual of unknowns x (B, UNKNOWNS), pixels."""
        error = self.project(self.points(x[:, None]))[:, 0] - self.uv
        return np.sqrt(np.mean(np.sum(error**2, axis=-1), axis=-1))

    def relative(self, x: np.ndarray) -> np.ndarray:
        """(B,) RMS reprojection residual over the hand's length in the image at the solution's depth."""
        return self.rms_px(x) / _image_length(x, self.k, self.hand_length_m)

    def solve(self, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Solutions (B, UNKNOWNS) from starts x0 (B, UNKNOWNS) and their robust costs (B,).

        Levenberg-Marquardt on the robust cost, every frame at once: each step solves the normal equations
        reweighted by the loss (iteratively reweighted least squares), damped by each frame's own factor, and is
        kept only where it lowers that frame's cost; unknowns leaving their bounds are clipped back."""
        x = np.clip(x0, _LOWER, _UPPER)
        residual, jacobian = self.linearise(x)
        cost = _robust_cost(residual)
        damping = np.full(len(x), INITIAL_DAMPING)
        active = np.flatnonzero(np.isfinite(cost))
        for _ in range(MAX_ITERATIONS):
            if not len(active):
                break
            r, j = residual[active], jacobian[active]
            weight = 1.0 / (1.0 + (r / ROBUST_SCALE) ** 2)
            weighted = j * weight[..., None]
            normal = weighted.swapaxes(1, 2) @ j
            gradient = np.einsum("bri,br->bi", weighted, r)
            diagonal = np.einsum("bii->bi", normal) + 1e-12
            step = np.linalg.solve(
                normal + (damping[active, None, None] * diagonal[:, :, None]) * np.eye(UNKNOWNS), -gradient[..., None]
            )
            trial = _step(x[active], step[..., 0])
            trial_cost = _robust_cost(self.take(active).rows(trial[:, None])[:, 0])
            better = trial_cost < cost[active]
            gain = (cost[active] - trial_cost) / np.maximum(cost[active], 1e-30)
            kept = active[better]
            x[kept], cost[kept] = trial[better], trial_cost[better]
            damping[active] = np.where(better, damping[active] / 3.0, damping[active] * 4.0)
            if len(kept):
                residual[kept], jacobian[kept] = self.take(kept).linearise(x[kept])
            done = (better & (gain < CONVERGED_GAIN)) | (damping[active] > MAX_DAMPING)
            active = active[~done]
        return x, cost


def _step(x: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Unknowns x (B, UNKNOWNS) moved by `step` (B, UNKNOWNS): the rotation turned by step[:, :3] (a rotation
    vector in the camera frame, applied after it), the rest added, the joint angles clipped to their limits."""
    out = np.clip(x + step, _LOWER, _UPPER)
    out[:, :3] = (Rotation.from_rotvec(step[:, :3]) * Rotation.from_rotvec(x[:, :3])).as_rotvec()
    return out


def _robust_cost(residual: np.ndarray) -> np.ndarray:
    """(B,) the Cauchy cost of residuals (B, R): what least_squares(loss="cauchy", f_scale=ROBUST_SCALE) minimises."""
    return 0.5 * ROBUST_SCALE**2 * np.sum(np.log1p((residual / ROBUST_SCALE) ** 2), axis=-1)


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
    index = np.flatnonzero(detected)
    if len(index):
        rest = skeleton.keypoints(skeleton.REST, hand_length_m, left)
        seen = [_mediapipe_turn(uv[i], world[i], k) for i in index]
        starts = np.array(
            [[_rigid_start(rest, uv[i], k), *_palm_starts(rest, uv[i], world[i], k, s)] for i, s in zip(index, seen)]
        )
        frames = _Frames(
            np.ascontiguousarray(uv[index]), k, hand_length_m, left, _image_length(starts[:, 1], k, hand_length_m)
        )
        x = _fit(frames, starts)
        points = frames.points(x[:, None])[:, 0]
        out_points[index] = points
        fitted = Rotation.from_rotvec(x[:, :3]) * Rotation.from_matrix(palm_frame(rest))
        shown = Rotation.from_matrix(np.stack([s @ palm_frame(world[i]) for i, s in zip(index, seen)]))
        out_rotations[index] = _blend(fitted, shown).as_matrix()
        out_angles[index] = x[:, POSE:]
        out_rms[index] = frames.rms_px(x)
        out_relative[index] = frames.relative(x)
        measured[index] = (out_relative[index] <= MEASURED_MAX_RESIDUAL) & (points[..., 2].min(axis=1) > MIN_DEPTH_M)
    return HandFit(out_points, out_rotations, out_angles, out_relative, out_rms, measured, hand_length_m)


def _fit(frames: _Frames, starts: np.ndarray) -> np.ndarray:
    """Solutions (B, UNKNOWNS) for the tracked frames in order, from their starting points (B, 3, UNKNOWNS): the
    relaxed hand posed rigidly on all 21 keypoints, then the palm's two poses (_palm_starts).

    Every frame is solved from the rigid pose, which one misplaced palm keypoint cannot tilt, and from the palm's
    pose nearer MediaPipe's rotation; then again from the palm's other pose and from its neighbours' solutions, a
    forward and a backward warm start, keeping the lowest cost. All three are tried on every frame, not only on
    those fitted worse than 3% of the hand's length: a frame can sit in the wrong one of the palm's two poses and
    still explain its keypoints that well. On the stub's videos: displacement 2.49 -> 2.30 cm, first-frame-depth
    wrist error 2.32 -> 2.11 cm (the palm's other pose on every frame and the neighbours only on the poor ones:
    2.28 and 2.16 cm; the neighbours on every frame and the other pose only on the poor ones: 2.63 and 2.30 cm); a
    second pass from the improved neighbours moved no figure by more than 0.06 cm, none for the better."""
    x, cost = _best(frames, [starts[:, 0], starts[:, 1]])
    frame = np.arange(len(x))
    tries = [starts[:, 2], x[np.maximum(frame - 1, 0)], x[np.minimum(frame + 1, len(x) - 1)]]
    x, _ = _best(frames, tries, (x, cost))
    return x


def _best(
    frames: _Frames, starts: list[np.ndarray], incumbent: tuple[np.ndarray, np.ndarray] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the lowest-cost solution (B, UNKNOWNS) from the starting points `starts` (each (B, UNKNOWNS)),
    or the incumbent's (solutions, costs) where none beats it; and its cost (B,)."""
    best_x, best_cost = incumbent if incumbent is not None else frames.solve(starts.pop(0))
    best_x, best_cost = best_x.copy(), best_cost.copy()
    for start in starts:
        x, cost = frames.solve(start)
        better = cost < best_cost
        best_x[better], best_cost[better] = x[better], cost[better]
    return best_x, best_cost


def _image_length(x: np.ndarray, k: np.ndarray, hand_length_m: float) -> np.ndarray:
    """(N,) the hand's length in the image at the wrist's depth, pixels, for unknowns x (N, UNKNOWNS)."""
    return float(np.mean(np.diag(k)[:2])) * hand_length_m / np.maximum(x[:, 5], MIN_DEPTH_M)


def _palm_starts(
    rest: np.ndarray, uv: np.ndarray, world: np.ndarray, k: np.ndarray, turn: np.ndarray
) -> list[np.ndarray]:
    """Two starting points (UNKNOWNS,) for one frame: the relaxed hand with its rigid palm posed on the five
    palm keypoints by IPPE, first the pose nearer the rotation MediaPipe's 3D landmarks show (world (21, 3)
    turned into the camera by `turn`, _mediapipe_turn), then the other."""
    model = np.ascontiguousarray(rest[PALM])
    palm_uv = np.ascontiguousarray(uv[PALM])
    _, rvecs, tvecs, _ = cv2.solvePnPGeneric(model, palm_uv, k, None, flags=cv2.SOLVEPNP_IPPE)
    seen = turn @ _kabsch(model, world[PALM])
    turns = [np.linalg.norm(cv2.Rodrigues(cv2.Rodrigues(r)[0] @ seen.T)[0]) for r in rvecs]
    return [np.r_[rvecs[j].ravel(), tvecs[j].ravel(), skeleton.REST] for j in np.argsort(turns)]


def _rigid_start(rest: np.ndarray, uv: np.ndarray, k: np.ndarray) -> np.ndarray:
    """A starting point (UNKNOWNS,): the relaxed hand `rest` (21, 3) posed rigidly on all 21 keypoints by SQPnP
    (the global optimum of its reprojection error)."""
    rvec, tvec = _pnp(rest, uv, k)
    return np.r_[rvec.ravel(), tvec.ravel(), skeleton.REST]


def _blend(fitted: Rotation, shown: Rotation) -> Rotation:
    """The rotations MEDIAPIPE_TURN_WEIGHT of the way (on the geodesic) from the fitted palm's to MediaPipe's,
    frame by frame."""
    return fitted * Rotation.from_rotvec(MEDIAPIPE_TURN_WEIGHT * (fitted.inv() * shown).as_rotvec())


def _mediapipe_turn(uv: np.ndarray, world: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) of MediaPipe's world landmarks (21, 3) into the camera frame: SQPnP (the global optimum of
    the reprojection error) against the 2D keypoints (21, 2). Their axes are only roughly the camera's."""
    rvec, _ = _pnp(world, uv, k)
    return cv2.Rodrigues(rvec)[0]


def _pnp(points: np.ndarray, uv: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pose (rotation vector, translation) of `points` (N, 3) that best reprojects them onto uv (N, 2): SQPnP,
    the global optimum. SQPnP refuses some point sets outright (an assertion on their spread, met by a hand seen
    through a field of view of 1-2 degrees); Levenberg-Marquardt from OpenCV's own start takes those."""
    uv = np.ascontiguousarray(uv)
    try:
        _, rvec, tvec = cv2.solvePnP(points, uv, k, None, flags=cv2.SOLVEPNP_SQPNP)
    except cv2.error:
        _, rvec, tvec = cv2.solvePnP(points, uv, k, None, flags=cv2.SOLVEPNP_ITERATIVE)
    return rvec, tvec


def _kabsch(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The rotation (3, 3) that best turns the centred `source` points (N, 3) onto the centred `target`."""
    u, _, vt = np.linalg.svd((target - target.mean(axis=0)).T @ (source - source.mean(axis=0)))
    return u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
