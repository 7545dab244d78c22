"""The hand's size from a depth map of the first frame, fitted over the whole hand's area.

A depth camera (or the paper's MegaSaM) sees the skin, not the joint centres the keypoints are: the fitted hand of
the first frame is given a surface, a capsule around every bone (hand_skeleton.BONES) whose radius is how far the
joint centres lie beneath the skin (hand_skeleton.SKIN_DEPTH_M), and rays through the pixels of the hand's region
are cast against it. Since a perspective image cannot tell a larger hand farther away from a smaller one nearer,
the same fit at scale s has the surface depth s z(u, v) at every pixel; s is fitted to the depth map D over all
pixels both see, with a robust loss, so that the table behind the hand's edge, an object in front of a finger or a
few pixels of misfit do not move it.

Camera frame: OpenCV axes, meters; pixels of the video's frames.
"""

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from services.extractor import hand_skeleton as skeleton

STRIDE_PX = 2
"""Pixels of the hand's region sampled in each direction: every second one (a hand 100 px long gives ~1500)."""
ROBUST_SCALE_M = 0.01
"""Depth residual where the soft-L1 loss turns linear, meters: a finger's thickness. The background behind the
hand's outline is tens of centimetres off and counts for little."""
INLIER_M = 3 * ROBUST_SCALE_M
"""Residuals within this count toward the reported RMS residual."""
MIN_PIXELS = 30
"""Fewer pixels seen by both the depth map and the hand's surface than this: the depth map is not used."""
SCALE_RANGE = (0.6, 1.6)
"""The scale is kept within these factors of the population prior (a child's hand to the largest adult's)."""


@dataclass(frozen=True)
class DepthFit:
    scale: float
    """Factor taking the fit at the prior size to the depth map's."""
    residual_m: float
    """RMS of (depth map - fitted surface) over the inlier pixels, meters."""
    pixels: int
    """Pixels the fit used."""


def fit_depth(keypoints: np.ndarray, hand_length_m: float, depth_m: np.ndarray, k: np.ndarray) -> DepthFit | None:
    """Scale for the hand fitted in the first frame (keypoints (21, 3), camera frame, meters, for a hand of
    `hand_length_m`) that best matches the depth map (H, W) in meters (0 = unknown), intrinsics k (3, 3); None
    when too few of the hand's pixels have a depth."""
    radii = skeleton.SKIN_DEPTH_M * (hand_length_m / skeleton.HAND_LENGTH_M)
    u, v = _region(keypoints, radii, k, depth_m.shape)
    measured = depth_m[v, u]
    rays = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones(len(u))], axis=1)
    surface = surface_depth(rays, keypoints, radii)
    both = (measured > 0) & np.isfinite(surface)
    if both.sum() < MIN_PIXELS:
        return None
    seen, model = measured[both], surface[both]
    lower, upper = SCALE_RANGE
    start = float(np.clip(np.median(seen / model), lower + 1e-6, upper - 1e-6))
    result = least_squares(
        lambda s: seen - s[0] * model, [start], bounds=([lower], [upper]), loss="soft_l1", f_scale=ROBUST_SCALE_M
    )
    scale = float(result.x[0])
    residual = seen - scale * model
    inliers = np.abs(residual) <= INLIER_M
    rms = float(np.sqrt(np.mean(residual[inliers] ** 2))) if inliers.any() else float(np.abs(residual).min())
    return DepthFit(scale, rms, int(both.sum()))


def _region(
    keypoints: np.ndarray, radii: np.ndarray, k: np.ndarray, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Pixel columns and rows (N,) of the hand's bounding box (its keypoints' projections widened by the thickest
    capsule), every STRIDE_PX, inside the image of `shape` (H, W)."""
    uv = keypoints[:, :2] / keypoints[:, 2:] * np.diag(k)[:2] + k[:2, 2]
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
