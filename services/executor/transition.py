"""The motion between two consecutive waypoints, made to follow the target path between them.

The joint trajectory is linear in joint space between the configurations it passes through, while the target path
between two video frames is linear in position and a slerp in rotation (R). The two part by a second-order amount
for a small step, but by up to tens of centimetres where the step is large (a fast or noisy stretch of the hand
path, an orientation that turns half a turn in a frame) or where the IK changed branch (a recovery seed reached the
waypoint with the arm in another configuration). `follow` checks the joint midpoint of a step against the target
midpoint and, where they part by more than the tolerances beyond the step's own residuals, solves the target
midpoint (warm-started from the joint midpoint) and recurses on both halves. A step still off the path after
MAX_DEPTH bisections (a change of branch: the arm must leave the path to reconfigure) is reported through its
residuals, so the waypoint it leads to is not counted as reached.
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from services.executor.ik import DampedLeastSquaresIK

MAX_DEPTH = 6
"""Bisections of one frame-to-frame step at most (up to 64 sub-steps): a half turn of the palm in one frame, the
largest orientation change, then moves by 0.05 rad per sub-step, and a 0.6 rad step of every joint (about 10 rad/s
at 16 fps) is followed within the tolerances; a change of branch still parts from the path at that depth."""

OFF_PATH_SAMPLES = np.linspace(0.0, 1.0, 17)[1:-1]
"""Where a step that stays off the path is measured (fractions of it): a change of branch is not a small
second-order bend, so its midpoint alone can understate how far the arm leaves the path."""


@dataclass(frozen=True)
class Transition:
    fractions: list[float]  # in (0, 1], of the step from a to b, of each configuration in `q` (the last is 1)
    q: list[np.ndarray]  # rad, the configurations the arm passes through after qa, ending with qb
    # Largest residual of an added configuration, or deviation of a step off the path, that exceeds the ends'
    # residuals by more than the tolerances; 0 when the motion follows the path.
    position_error: float  # m
    rotation_error: float  # rad
    iterations: int  # IK iterations spent on midpoints


def interpolate(a: pin.SE3, b: pin.SE3, w: float) -> pin.SE3:
    """The pose a fraction w of the way from a to b: linear in position, slerp in rotation (as the target path
    between frames)."""
    rotation = a.rotation @ pin.exp3(w * pin.log3(a.rotation.T @ b.rotation))
    return pin.SE3(rotation, (1 - w) * a.translation + w * b.translation)


def pose_error(pose: pin.SE3, target: pin.SE3) -> tuple[float, float]:
    """Position (m) and rotation (rad) residual of `pose` from `target`, as the IK measures them."""
    error = pose.actInv(target)
    return float(np.linalg.norm(error.translation)), float(np.linalg.norm(pin.log3(error.rotation)))


def follow(
    solver: DampedLeastSquaresIK,
    a: pin.SE3,
    qa: np.ndarray,
    b: pin.SE3,
    qb: np.ndarray,
    ends: tuple[float, float],
    max_iterations: int,
) -> Transition:
    """The configurations from qa (solving a) to qb (solving b) whose joint-linear motion follows the target path
    from a to b within the tolerances beyond `ends` (the larger residuals of the two waypoints, m and rad).
    Midpoints are solved warm-started from the joint midpoint, with at most `max_iterations` iterations."""
    fractions: list[float] = []
    configurations: list[np.ndarray] = []
    worst = [0.0, 0.0]
    iterations = 0
    o = solver.options

    def step(
        a: pin.SE3,
        qa: np.ndarray,
        b: pin.SE3,
        qb: np.ndarray,
        lo: float,
        hi: float,
        depth: int,
        ends: tuple[float, float],
    ) -> None:
        nonlocal iterations
        target = interpolate(a, b, 0.5)
        q_mid = 0.5 * (qa + qb)
        p, r = pose_error(solver.robot.ee_pose(q_mid, solver.data), target)
        off = (p - ends[0] > o.position_tolerance, r - ends[1] > o.rotation_tolerance)
        if not any(off) or depth == MAX_DEPTH:
            if any(off):  # still off the path: the arm leaves it here, by as much as the step's samples show
                for w in OFF_PATH_SAMPLES:
                    p, r = pose_error(solver.robot.ee_pose((1 - w) * qa + w * qb, solver.data), interpolate(a, b, w))
                    worst[0], worst[1] = max(worst[0], p), max(worst[1], r)
            fractions.append(hi)
            configurations.append(qb)
            return
        # No posture pull: the midpoint should stay between its neighbours, not drift toward one of them.
        sol = solver.solve(target, q_mid, max_iterations=max_iterations)
        iterations += sol.iterations
        # A midpoint no closer than the ends is no news (the arm comes from or goes to a pose out of reach); one
        # farther out of reach than both ends is a stretch of the path the arm cannot follow.
        if sol.position_error - ends[0] > o.position_tolerance:
            worst[0] = max(worst[0], sol.position_error)
        if sol.rotation_error - ends[1] > o.rotation_tolerance:
            worst[1] = max(worst[1], sol.rotation_error)
        middle = 0.5 * (lo + hi)
        halves = (max(ends[0], sol.position_error), max(ends[1], sol.rotation_error))
        step(a, qa, target, sol.q, lo, middle, depth + 1, halves)
        step(target, sol.q, b, qb, middle, hi, depth + 1, halves)

    step(a, qa, b, qb, 0.0, 1.0, 0, ends)
    return Transition(fractions, configurations, worst[0], worst[1], iterations)
