"""Temporal completion and causal smoothing of a wrist trajectory (the paper's "Temporal Completion and Smoothing").

Frames without a usable measurement are filled in: positions linearly interpolated, rotations SLERPed between the
neighbouring measured frames, and runs before the first or after the last measured frame hold that frame's value.
A measured rotation far from those of the frames around it (rotation_inliers: a palm seen from the wrong side) is
filled in like a missing one. Before all this, the lifting replaces each measured frame's depth by the running
median of its neighbours' (running_median, lifting.DEPTH_MEDIAN_HALF_WINDOW).
Then a causal Savitzky-Golay filter runs over positions and quaternion components: the output at frame t is the
value at t of the polynomial (order d) fitted to frames t-w+1..t, so it never depends on later frames, and it
follows polynomial motion up to order d without lag. Quaternions are made sign-continuous first (q and -q are one
rotation; the filter must not average across a flip) and re-normalised after.
"""

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.signal import savgol_coeffs
from scipy.spatial.transform import Rotation, Slerp


@dataclass(frozen=True)
class SmoothingConfig:
    """Causal Savitzky-Golay settings, in frames."""

    window: int = 9
    """Frames in each fit: 9 frames span 0.5 s at the planner's 16 fps, about the duration of a grasp closing."""
    order: int = 2
    """Polynomial order: 2 follows constant acceleration (the middle of a minimum-jerk reach) without bias."""

    def __post_init__(self) -> None:
        if self.window < 1:
            raise ValueError(f"window must be at least 1 frame, got {self.window}")
        if not 0 <= self.order < self.window:
            raise ValueError(f"order must be in 0..window-1 ({self.window - 1}), got {self.order}")


OUTLIER_HALF_WINDOW = 4
"""Measured frames on either side of a rotation whose mean it is checked against: 9 frames, 0.5 s at 16 fps."""
OUTLIER_MAX_DEG = 45.0
"""A measured rotation farther than this from the mean of its window is an outlier. On the stub's videos 5% of the
measured frames have the palm turned by more than 90 deg from the truth's, the fitted palm and MediaPipe's together
(a tilted palm seen from its other side), and the causal filter carried each into the next 8 frames; left to the
fill instead, the stub's median rotation error went 12.8 -> 12.4 deg (45 and 60 deg tried, 12.4 and 12.5; windows of
4 and 8 frames a side, the same). Chosen on the stub; measured after on the mesh hand (p50 15.1 -> 13.7 deg, p5
17.0 -> 17.0, p95 17.1 -> 17.0) with no other figure changed."""


@lru_cache(maxsize=16)
def causal_savgol_matrix(length: int, window: int, order: int) -> np.ndarray:
    """(length, length) lower-triangular matrix F with y = F @ x the causal Savitzky-Golay filter of x.

    Row t fits frames max(0, t-w+1)..t; the first rows, with fewer than w frames behind them, fit what there is
    with order min(d, frames - 1), so the start is filtered less, never biased by padding.
    """
    matrix = np.zeros((length, length))
    for t in range(length):
        n = min(window, t + 1)
        matrix[t, t - n + 1 : t + 1] = savgol_coeffs(n, min(order, n - 1), pos=n - 1, use="dot") if n > 1 else 1.0
    return matrix


def causal_savgol(values: np.ndarray, config: SmoothingConfig) -> np.ndarray:
    """Causal Savitzky-Golay filter of `values` (T, ...) along axis 0; same units and shape as the input."""
    flat = np.asarray(values, dtype=float).reshape(len(values), -1)
    return (causal_savgol_matrix(len(flat), config.window, config.order) @ flat).reshape(np.shape(values))


def rotation_inliers(quaternions_wxyz: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(T,) bool: the `valid` rows of quaternions (T, 4) wxyz within OUTLIER_MAX_DEG of the chordal mean of the valid
    rotations around them (OUTLIER_HALF_WINDOW valid rows on either side, the row's own included); `valid` itself
    where that would keep none."""
    index = np.flatnonzero(valid)
    q = np.asarray(quaternions_wxyz, dtype=float)[index]
    # The chordal mean of a window is the top eigenvector of the sum of its q q^T (blind to q's sign): window sums
    # from one running sum of the outer products.
    outer = np.concatenate([np.zeros((1, 4, 4)), np.cumsum(q[:, :, None] * q[:, None, :], axis=0)])
    rows = np.arange(len(q))
    first = np.maximum(rows - OUTLIER_HALF_WINDOW, 0)
    last = np.minimum(rows + OUTLIER_HALF_WINDOW + 1, len(q))
    mean = np.linalg.eigh(outer[last] - outer[first])[1][:, :, -1]
    turn = 2.0 * np.degrees(np.arccos(np.clip(np.abs(np.einsum("ti,ti->t", mean, q)), 0.0, 1.0)))
    kept = np.zeros_like(valid, dtype=bool)
    kept[index] = turn <= OUTLIER_MAX_DEG
    return kept if kept.any() else np.asarray(valid, dtype=bool)


def running_median(values: np.ndarray, valid: np.ndarray, half_window: int) -> np.ndarray:
    """(T,) `values` (T,) with each valid row replaced by the median of the valid rows centred on it: up to
    `half_window` on either side, as many on each (fewer near the ends, the first and last row alone), so that a
    steady trend passes unchanged; rows that are not valid keep their value."""
    out = np.array(values, dtype=float)
    index = np.flatnonzero(valid)
    if not len(index):
        return out
    rows = np.arange(len(index))
    reach = np.minimum(np.minimum(rows, rows[::-1]), half_window)
    offsets = np.arange(-half_window, half_window + 1)
    gap = np.full(half_window, np.nan)
    windows = np.lib.stride_tricks.sliding_window_view(np.r_[gap, out[index], gap], 2 * half_window + 1)
    out[index] = np.nanmedian(np.where(np.abs(offsets) <= reach[:, None], windows, np.nan), axis=1)
    return out


def sign_continuous(quaternions: np.ndarray) -> np.ndarray:
    """Quaternions (T, 4) with signs flipped so that consecutive ones have a non-negative dot product."""
    q = np.asarray(quaternions, dtype=float)
    dots = np.einsum("ti,ti->t", q[1:], q[:-1])
    # Flipping q[t-1] flips the sign of its dot with q[t], so the flips needed accumulate as a running product.
    signs = np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])
    return q * signs[:, None]


def fill_positions(positions: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Positions (T, D) with rows where `valid` is False linearly interpolated in time, held before the first and
    after the last valid row. Needs at least one valid row."""
    frames = np.arange(len(positions))
    keep = np.flatnonzero(valid)
    return np.stack([np.interp(frames, keep, positions[keep, i]) for i in range(positions.shape[1])], axis=1)


def fill_rotations(quaternions_wxyz: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Quaternions (T, 4) wxyz with rows where `valid` is False SLERPed between the neighbouring valid rows (held
    at the ends), returned sign-continuous. Needs at least one valid row."""
    keep = np.flatnonzero(valid)
    frames = np.clip(np.arange(len(quaternions_wxyz)), keep[0], keep[-1])
    if len(keep) == 1:
        filled = np.repeat(quaternions_wxyz[keep], len(frames), axis=0)
    else:
        slerp = Slerp(keep, Rotation.from_quat(quaternions_wxyz[keep], scalar_first=True))
        filled = slerp(frames).as_quat(scalar_first=True)
        filled[keep] = quaternions_wxyz[keep]
    return sign_continuous(filled)


def smooth_rotations(quaternions_wxyz: np.ndarray, config: SmoothingConfig) -> np.ndarray:
    """Causal Savitzky-Golay on the components of sign-continuous quaternions (T, 4) wxyz, re-normalised."""
    smoothed = causal_savgol(sign_continuous(quaternions_wxyz), config)
    return smoothed / np.linalg.norm(smoothed, axis=1, keepdims=True)
