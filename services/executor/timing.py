"""Step 3: timing. The joint path (the IK path's configurations at their video times: one per video frame and those
added between frames to follow the target path, linear in between) is resampled at the control rate along a speed
profile that never runs ahead of the video, starts and ends at rest, and slows down wherever the sampled velocities
or accelerations would pass the joint limits.

The path parameter s is video time (s); the profile rho = ds/dtau (tau: robot time) is capped at 1 (the video's
pace) and, on each video segment, at the speed that keeps every joint under its velocity limit. Its growth is
bounded by a path acceleration (a forward and a backward pass, as in time-optimal path parameterisation), which
gives the ramps from and to rest. Sampled finite differences are then checked against the limits, and the profile
is lowered around every sample that passes one, until none does.
"""

import math
from dataclasses import dataclass

import numpy as np

VELOCITY_MARGIN = 0.95  # fraction of a velocity limit the profile aims for
ACCELERATION_MARGIN = 0.5  # fraction of an acceleration limit the ramps use
LEAD_IN_SPEED = 0.5  # fraction of the velocity limits at which the lead-in from initial_q moves
SUBSTEPS_PER_SAMPLE = 4  # profile nodes per control period at the video's pace
LOCAL_PASSES = 40  # rounds of lowering the profile around violations before slowing everything
GLOBAL_PASSES = 30
_NO_LIMIT = 1e9


@dataclass(frozen=True)
class TimedTrajectory:
    """Joint trajectory sampled every 1/control_hz seconds; arrays (M, nq) in rad, rad/s, rad/s^2."""

    time_from_start: np.ndarray  # (M,) s
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    video_time: np.ndarray  # (M,) s, the video time each point follows; NaN during the lead-in
    lead_in_duration: float  # s


def finite_differences(q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference velocities and second-difference accelerations; zero at both ends (at rest)."""
    v = np.zeros_like(q)
    a = np.zeros_like(q)
    if len(q) > 2:
        v[1:-1] = (q[2:] - q[:-2]) / (2 * dt)
        a[1:-1] = (q[2:] - 2 * q[1:-1] + q[:-2]) / dt**2
    return v, a


def limit_ratios(q: np.ndarray, dt: float, vmax: np.ndarray, amax: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sample, the largest velocity and acceleration as a fraction of its limit. Besides the emitted central
    differences this covers each forward difference (the speed between two commands) and, at the ends, the
    acceleration needed to leave and reach rest within one period."""
    v, a = finite_differences(q, dt)
    rv = np.abs(v / vmax).max(axis=1) if len(q) else np.zeros(0)
    ra = np.abs(a / amax).max(axis=1) if len(q) else np.zeros(0)
    if len(q) > 1:
        step = np.abs(np.diff(q, axis=0) / dt / vmax).max(axis=1)
        rv[:-1] = np.maximum(rv[:-1], step)
        rv[1:] = np.maximum(rv[1:], step)
        ends = np.abs(np.array([q[1] - q[0], q[-1] - q[-2]]) / dt**2 / amax).max(axis=1)
        ra[[0, 1]] = np.maximum(ra[[0, 1]], ends[0])
        ra[[-1, -2]] = np.maximum(ra[[-1, -2]], ends[1])
    return rv, ra


class _Path:
    """Piecewise-linear joint path over knots s (s), refined into profile nodes."""

    def __init__(self, s: np.ndarray, q: np.ndarray, dt: float, vmax: np.ndarray, amax: np.ndarray) -> None:
        self.s, self.q = s, q
        slope = np.diff(q, axis=0) / np.diff(s)[:, None]  # (K, nq) rad per second of video
        with np.errstate(divide="ignore"):
            seg_cap = np.minimum(1.0, (VELOCITY_MARGIN * vmax / np.abs(slope)).min(axis=1))
            seg_acc = np.minimum(_NO_LIMIT, (ACCELERATION_MARGIN * amax / np.abs(slope)).min(axis=1))
            # Passing a knot where the slope turns by dD at speed rho puts up to |dD| rho dt of second
            # difference between three samples: the corner speed that keeps it under the acceleration limit.
            corner = (ACCELERATION_MARGIN * amax * dt / np.abs(np.diff(slope, axis=0))).min(axis=1)
        counts = np.maximum(2, np.ceil(np.diff(s) / (dt / SUBSTEPS_PER_SAMPLE)).astype(int))
        self.nodes = np.concatenate(
            [np.linspace(a, b, n, endpoint=False) for a, b, n in zip(s[:-1], s[1:], counts)] + [s[-1:]]
        )
        segment = np.repeat(np.arange(len(counts)), counts)
        self.acc = seg_acc[segment].copy()  # per sub-step, largest d(rho)/dtau
        cap = seg_cap[segment]
        self.cap = np.minimum(np.r_[cap, 0.0], np.r_[0.0, cap])  # per node, largest rho; 0 at both ends
        knots = np.r_[0, np.cumsum(counts)]
        self.cap[knots[1:-1]] = np.minimum(self.cap[knots[1:-1]], corner)

    def profile(self) -> np.ndarray:
        """rho at every node: under the caps, growth bounded by the path accelerations."""
        ds = np.diff(self.nodes)
        rho = self.cap.copy()
        for j in range(len(ds)):
            rho[j + 1] = min(rho[j + 1], math.sqrt(rho[j] ** 2 + 2 * self.acc[j] * ds[j]))
        for j in range(len(ds) - 1, -1, -1):
            rho[j] = min(rho[j], math.sqrt(rho[j + 1] ** 2 + 2 * self.acc[j] * ds[j]))
        return rho

    def sample(self, dt: float) -> np.ndarray:
        """Path parameters s at robot times 0, dt, 2 dt, ... along the current profile, slowed down by up to one
        period overall so that the last sample lands exactly on the end of the path."""
        rho = self.profile()
        ds = np.diff(self.nodes)
        dtau = 2 * ds / (rho[:-1] + rho[1:])
        tau = np.r_[0.0, np.cumsum(dtau)]
        count = max(1, math.ceil(tau[-1] / dt - 1e-9))
        scale = count * dt / tau[-1]
        t = np.arange(count + 1) * dt / scale
        j = np.clip(np.searchsorted(tau, t, side="right") - 1, 0, len(ds) - 1)
        u = t - tau[j]
        accel = (rho[j + 1] ** 2 - rho[j] ** 2) / (2 * ds[j])
        s = np.clip(self.nodes[j] + rho[j] * u + 0.5 * accel * u**2, self.nodes[j], self.nodes[j + 1])
        s[-1] = self.nodes[-1]
        return s

    def positions(self, s: np.ndarray) -> np.ndarray:
        """Joint positions at path parameters s, never outside the knots' range (so never past a limit)."""
        k = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2)
        w = ((s - self.s[k]) / (self.s[k + 1] - self.s[k]))[:, None]
        return np.clip((1 - w) * self.q[k] + w * self.q[k + 1], self.q.min(axis=0), self.q.max(axis=0))

    def slow_down(self, s_from: float, s_to: float, factor: float) -> None:
        """Lower the profile on the nodes and sub-steps that overlap [s_from, s_to] by `factor` (< 1)."""
        self.cap[(self.nodes >= s_from) & (self.nodes <= s_to)] *= factor
        self.acc[(self.nodes[1:] >= s_from) & (self.nodes[:-1] <= s_to)] *= factor


def retime(
    q: np.ndarray,
    times: np.ndarray,
    control_hz: float,
    max_velocity: np.ndarray,
    max_acceleration: np.ndarray,
    initial_q: np.ndarray | None = None,
) -> TimedTrajectory:
    """Resample joint waypoints `q` (N, nq; rad) at video `times` (N,; s, increasing) to the control rate.

    With `initial_q`, a lead-in segment first moves from it to q[0] at LEAD_IN_SPEED of the velocity limits;
    the first point is then exactly initial_q. Every point satisfies the limits on the finite differences that
    `limit_ratios` checks, with zero velocity and acceleration at both ends.
    """
    dt = 1.0 / control_hz
    q = np.asarray(q, dtype=float)
    s = np.asarray(times, dtype=float) - float(times[0])
    lead_in = 0.0
    if initial_q is not None and np.any(q[0] != initial_q):
        lead_in = max(dt, float(np.max(np.abs(q[0] - initial_q) / (LEAD_IN_SPEED * max_velocity))))
        s, q = np.r_[-lead_in, s], np.vstack([initial_q, q])
    if len(s) == 1:
        zero = np.zeros((1, q.shape[1]))
        return TimedTrajectory(np.zeros(1), q.copy(), zero, zero.copy(), s + times[0], 0.0)

    path = _Path(s, q, dt, max_velocity, max_acceleration)
    for attempt in range(LOCAL_PASSES + GLOBAL_PASSES):
        samples = path.sample(dt)
        positions = path.positions(samples)
        rv, ra = limit_ratios(positions, dt, max_velocity, max_acceleration)
        worst = np.maximum(rv, ra)
        if worst.max() <= 1.0:
            break
        if attempt >= LOCAL_PASSES:
            path.slow_down(-math.inf, math.inf, 0.9 / float(worst.max()))
            continue
        for i in np.flatnonzero(worst > 1.0).tolist():
            lo, hi = samples[max(i - 1, 0)], samples[min(i + 1, len(samples) - 1)]
            path.slow_down(lo, hi, 0.9 / float(worst[i]))
    else:
        raise RuntimeError(f"retiming did not meet the joint limits (worst ratio {worst.max():.3f})")

    velocities, accelerations = finite_differences(positions, dt)
    video_time = np.where(samples >= 0, samples + float(times[0]), np.nan)
    lead_in_time = float(np.searchsorted(samples, 0.0) * dt) if lead_in else 0.0
    return TimedTrajectory(
        time_from_start=np.arange(len(samples)) * dt,
        positions=positions,
        velocities=velocities,
        accelerations=accelerations,
        video_time=video_time,
        lead_in_duration=lead_in_time,
    )
