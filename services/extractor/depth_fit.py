"""The hand's size and first-frame pose from a depth map of the first frame, fitted over the whole hand's area.

A depth camera (or the paper's MegaSaM) sees the skin, not the joint centres the keypoints are: the fitted hand of
the first frame is given a surface, a capsule around every bone (hand_skeleton.BONES) whose radius is how far the
joint centres lie beneath the skin (hand_skeleton.SKIN_DEPTH_M), and rays through the pixels of the hand's region
are cast against it. A perspective image cannot tell a larger hand farther away from a smaller one nearer, nor,
from a hand's outline alone, how far it is tilted toward the camera; the depth map can tell both.

    fit_depth
      1. the scale alone: the fit at scale s has the surface depth s z(u, v) at every pixel, and s is fitted to the
         depth map D over all pixels both see, with a robust loss (the table behind the hand's edge, an object in
         front of a finger or a few pixels of misfit do not move it)
      2. the pose with it: from there the hand (its joint angles as fitted) is turned about its centre, shifted
         and scaled to fit the depth over the hand's region and, with KEYPOINT_SHARE of the weight, its 2D
         keypoints, which hold it where the image shows it; a tilt the 2D keypoints read wrongly is undone here
      3. the refined wrist is where the depth map puts the first frame's hand; lifting scales the video to it

Camera frame: OpenCV axes, meters; pixels of the video's frames.
"""

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from services.extractor import hand_skeleton as skeleton
from services.extractor.hand_fit import KEYPOINT_WEIGHTS, ROBUST_SCALE
from shared.geometry import project

STRIDE_PX = 2
"""Pixels of the hand's region sampled in each direction: every second one (a hand 100 px long gives ~1500)."""
ROBUST_SCALE_M = 0.01
"""Depth residual where the soft-L1 loss turns linear, meters: a finger's thickness. The background behind the
hand's outline is tens of centimetres off and counts for little."""
INLIER_M = 3 * ROBUST_SCALE_M
"""Residuals within this count toward the reported RMS residual."""
MAX_PIXELS = 600
"""Pixels with a depth the fit uses at most, evenly spread over the hand's region: the pose refinement casts them
against the hand in every evaluation (a hand 300 px long has 6000 at STRIDE_PX). On the stub's videos 1500 pixels
and 60 steps gave a first-frame-depth wrist error of 2.09 cm, 600 and 10 steps 2.15 at a fifth of the time
(60-150 ms per video on one core)."""
MIN_PIXELS = 30
"""Fewer pixels seen by both the depth map and the hand's surface than this: the depth map is not used."""
SCALE_RANGE = (0.6, 1.6)
"""The scale is kept within these factors of the population prior (a child's hand to the largest adult's)."""
KEYPOINT_SHARE = 0.25
"""Weight of the 2D keypoints' term against the depth term in the pose refinement (each a mean of robust costs:
depth residuals in ROBUST_SCALE_M, reprojection residuals in hand_fit.ROBUST_SCALE hand lengths in the image).
Chosen on the stub's videos (0.1 to 3 tried, with the first frame alone as the video's start: first-frame-depth
wrist error 2.44, 2.38, 2.42, 2.50 cm at 0.1, 0.25, 1, 3; 2.52 with the scale alone)."""
MISS_M = 0.05
"""Depth residual charged for a pixel of the depth map's hand that the posed model misses: sliding the hand off
pixels it fits badly costs as much as a bad fit there, so the refinement keeps the hand over them."""
MAX_EVALUATIONS = 10
"""Steps of the pose refinement at most (each evaluates the residuals 8 times: 7 unknowns by forward differences)."""


@dataclass(frozen=True)
class DepthFit:
    wrist: np.ndarray
    """(3,) the first frame's wrist keypoint as the depth map places it, camera frame, meters."""
    size: float
    """The refined hand's size over the fitted hand's."""
    residual_m: float
    """RMS of (depth map - fitted surface) over the inlier pixels, meters."""
    pixels: int
    """Pixels the fit used."""


@dataclass(frozen=True)
class DepthUnused:
    """Why a depth map was not used, in words for the user."""

    reason: str


def fit_depth(
    keypoints: np.ndarray, uv: np.ndarray, hand_length_m: float, depth_m: np.ndarray, k: np.ndarray
) -> DepthFit | DepthUnused:
    """Where the depth map (H, W) in meters (0 = unknown) puts the hand fitted in the first frame (keypoints
    (21, 3), camera frame, meters, for a hand of `hand_length_m`; its 2D keypoints uv (21, 2), pixels), intrinsics
    k (3, 3). Not used when too few of the hand's pixels have a depth, before or after the pose is refined, or when
    the depth map puts the hand outside SCALE_RANGE of the prior's depth: a map in other units than millimetres (a
    hand at a tenth of its depth), or of another image than this first frame."""
    radii = skeleton.SKIN_DEPTH_M * (hand_length_m / skeleton.HAND_LENGTH_M)
    u, v = _region(keypoints, radii, k, depth_m.shape)
    measured = depth_m[v, u]
    known = np.flatnonzero(measured > 0)
    known = known[np.linspace(0, len(known) - 1, min(len(known), MAX_PIXELS)).astype(int)]
    u, v, measured = u[known], v[known], measured[known]
    rays = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones(len(u))], axis=1)
    surface = surface_depth(rays, keypoints, radii)
    both = np.isfinite(surface)
    if both.sum() < MIN_PIXELS:
        return DepthUnused(f"{int(both.sum())} of the first frame's hand pixels have a depth, {MIN_PIXELS} needed")
    seen, model = measured[both], surface[both]
    lower, upper = SCALE_RANGE
    ratio = float(np.median(seen / model))
    if not lower <= ratio <= upper:
        return DepthUnused(
            f"it puts the first frame's hand at {ratio:.2f} times the depth at which a hand of adult size looks as "
            f"large ({lower:g}-{upper:g} taken): is it in millimetres, and of this video's first frame?"
        )
    start = float(np.clip(ratio, lower + 1e-6, upper - 1e-6))
    result = least_squares(
        lambda s: seen - s[0] * model, [start], bounds=([lower], [upper]), loss="soft_l1", f_scale=ROBUST_SCALE_M
    )
    posed, size = _refine_pose(keypoints, uv, radii, hand_length_m, float(result.x[0]), rays, measured, k)
    residual = measured - surface_depth(rays, posed, radii * size)
    residual = residual[np.isfinite(residual)]
    if len(residual) < MIN_PIXELS:
        return DepthUnused("no pose of the hand explains its depth (the fitted hand slid off the hand it shows)")
    inliers = np.abs(residual) <= INLIER_M
    rms = float(np.sqrt(np.mean(residual[inliers] ** 2))) if inliers.any() else float(np.abs(residual).min())
    return DepthFit(posed[0], size, rms, len(residual))


def _refine_pose(
    keypoints: np.ndarray,
    uv: np.ndarray,
    radii: np.ndarray,
    hand_length_m: float,
    scale: float,
    rays: np.ndarray,
    measured: np.ndarray,
    k: np.ndarray,
) -> tuple[np.ndarray, float]:
    """The first frame's keypoints (21, 3) turned about their centre, shifted and scaled (from `scale`) to fit the
    depth `measured` (N,) along `rays` (N, 3; z = 1) and the 2D keypoints uv (21, 2) (fit_depth, step 2), for a hand
    of `hand_length_m`; and the scale they were given."""
    centre = keypoints.mean(axis=0)
    image_length = float(np.mean(np.diag(k)[:2])) * hand_length_m / centre[2]
    keypoint_weight = np.sqrt(KEYPOINT_SHARE / KEYPOINT_WEIGHTS.sum()) * KEYPOINT_WEIGHTS[:, None]
    depth_weight = np.sqrt(1.0 / len(measured))

    def posed(p: np.ndarray) -> np.ndarray:
        return p[0] * ((keypoints - centre) @ Rotation.from_rotvec(p[1:4]).as_matrix().T + centre + p[4:7])

    def residuals(p: np.ndarray) -> np.ndarray:
        points = posed(p)
        surface = surface_depth(rays, points, radii * p[0])
        depth = np.where(np.isfinite(surface), measured - surface, MISS_M) / ROBUST_SCALE_M
        pixels = (_project(points, k) - uv) / (ROBUST_SCALE * image_length)
        return np.r_[depth_weight * _soft_l1(depth), (keypoint_weight * _soft_l1(pixels)).ravel()]

    start = np.r_[scale, np.zeros(6)]
    steps = np.r_[0.05, np.full(3, 0.05), np.full(3, 0.01)]
    result = least_squares(residuals, start, x_scale=steps, diff_step=1e-3, max_nfev=MAX_EVALUATIONS)
    return posed(result.x), float(result.x[0])


def _project(points: np.ndarray, k: np.ndarray) -> np.ndarray:
    return project(points, k[0, 0], k[1, 1], k[0, 2], k[1, 2])


def _soft_l1(residual: np.ndarray) -> np.ndarray:
    """Residuals whose squares are the soft-L1 costs of `residual` (in units of the loss's scale), signed."""
    return np.sign(residual) * np.sqrt(2.0 * (np.sqrt(1.0 + residual**2) - 1.0))


def _region(
    keypoints: np.ndarray, radii: np.ndarray, k: np.ndarray, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Pixel columns and rows (N,) of the hand's bounding box (its keypoints' projections widened by the thickest
    capsule), every STRIDE_PX, inside the image of `shape` (H, W)."""
    uv = _project(keypoints, k)
    margin = float(np.max(radii / keypoints[:, 2]) * k[0, 0]) + STRIDE_PX
    height, width = shape
    u0, v0 = np.maximum(np.floor(uv.min(axis=0) - margin), 0).astype(int)
    u1, v1 = np.minimum(np.ceil(uv.max(axis=0) + margin), [width - 1, height - 1]).astype(int)
    grid_u, grid_v = np.meshgrid(np.arange(u0, u1 + 1, STRIDE_PX), np.arange(v0, v1 + 1, STRIDE_PX))
    return grid_u.ravel(), grid_v.ravel()


def surface_depth(rays: np.ndarray, keypoints: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(N,) camera z of the nearest hit of rays (N, 3; z = 1) from the camera centre on the hand's capsules
    (BONES, radius the mean of the two ends' radii), inf where a ray misses the hand."""
    a = keypoints[[i for i, _ in skeleton.BONES]]
    b = keypoints[[j for _, j in skeleton.BONES]]
    r = (radii[[i for i, _ in skeleton.BONES]] + radii[[j for _, j in skeleton.BONES]]) / 2
    return np.minimum(_spheres(rays, keypoints, radii).min(axis=1), _cylinders(rays, a, b, r).min(axis=1))


def _spheres(rays: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(N, M) ray parameter (= camera z) of the front hit on each sphere, inf on a miss."""
    dd = np.einsum("ni,ni->n", rays, rays)[:, None]
    dc = rays @ centres.T
    disc = dc**2 - dd * (np.einsum("mi,mi->m", centres, centres) - radii**2)[None]
    t = (dc - np.sqrt(np.maximum(disc, 0.0))) / dd
    return np.where((disc >= 0) & (t > 0), t, np.inf)


def _cylinders(rays: np.ndarray, a: np.ndarray, b: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(N, M) ray parameter of the front hit on each capsule's cylindrical body (between its end caps), inf on a
    miss."""
    length = np.linalg.norm(b - a, axis=1)
    axis = (b - a) / length[:, None]
    origin = -a
    d_along = rays @ axis.T
    o_along = np.einsum("mi,mi->m", origin, axis)
    d_perp = rays[:, None, :] - d_along[..., None] * axis[None]
    o_perp = origin - o_along[:, None] * axis
    qa = np.einsum("nmi,nmi->nm", d_perp, d_perp)
    qb = np.einsum("nmi,mi->nm", d_perp, o_perp)
    qc = np.einsum("mi,mi->m", o_perp, o_perp) - r**2
    disc = qb**2 - qa * qc[None]
    t = (-qb - np.sqrt(np.maximum(disc, 0.0))) / np.maximum(qa, 1e-12)
    along = o_along[None] + t * d_along
    hit = (disc >= 0) & (t > 0) & (along >= 0) & (along <= length[None])
    return np.where(hit, t, np.inf)
