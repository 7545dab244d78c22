"""Step 2: IK along the path. The first waypoint is solved from several seeds (the current configuration when
known, the comfortable posture, mid-range, then random restarts), keeping the solution farthest from the limits
among the first few that reach it clear of collisions (it fixes the IK branch of the whole path); each later
waypoint is warm-started from the previous solution, which keeps the joint path continuous and takes a few
iterations, and the motion between two waypoints is made to follow the target path (`transition`). A waypoint that
stays out of reach keeps the lowest-error configuration found (the best reachable pose) and is flagged, as is one
the arm reaches only by leaving the path (a change of IK branch).

Given several candidate target paths (the default calibration's placements), `solve_best_path` keeps the first
that reaches every waypoint clear of collisions, else the clear one that reaches the most, else the one that
reaches the most."""

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from services.executor.alignment import AlignedPath
from services.executor.ik import DampedLeastSquaresIK, IKOptions, IKSolution
from services.executor.transition import follow

FIRST_RESTARTS = 30
"""Random seeds tried for the first waypoint after the given seeds fail (a mid-range seed alone reaches ~85%)."""

FIRST_CANDIDATES, FIRST_GOOD_MARGIN = 3, 0.05
"""The first waypoint fixes the IK branch of the whole path: a solution within 5% of a joint's range from its
limit leaves the next waypoints little room, so up to 3 reached solutions are compared for their distance to the
limits unless one is clear of them."""

CLEAR_STEP = 0.1
"""rad: a path counts as clear when its configurations are and so is the joint-linear motion between two of them,
checked every CLEAR_STEP of the joint that moves most (a change of branch can sweep the arm through its base
between two clear configurations, and the commands sample that motion)."""

RECOVERY_RESTARTS = 2
"""Random seeds tried for a later waypoint that the warm start does not reach (after the comfortable posture)."""

WARM_ITERATIONS = 20
"""Iteration cap of a warm-started waypoint or midpoint between two; it usually converges in 1-3."""

# Warm-started waypoints converge 10x below the reach tolerances, so that the arm tracks sub-millimetre motion
# smoothly instead of holding still until the error crosses the tolerance.
PATH_OPTIONS = IKOptions(convergence_factor=0.1)


@dataclass(frozen=True)
class PathSolution:
    q: np.ndarray  # (N, nq) rad, one configuration per waypoint (the best found where not reached)
    solutions: list[IKSolution]  # per waypoint; residuals cover the motion into it (see `solve_path`)
    knots: np.ndarray  # (M,) waypoint index (fractional between waypoints) of each configuration in `path`
    path: np.ndarray  # (M, nq) rad: the configurations the arm passes through, joint-linear in between

    @property
    def reached_fraction(self) -> float:
        return sum(s.reached for s in self.solutions) / len(self.solutions)


def solve_path(
    solver: DampedLeastSquaresIK,
    targets: list[pin.SE3],
    rng: np.random.Generator,
    initial_q: np.ndarray | None = None,
    max_unreached: int | None = None,
    free: Callable[[np.ndarray], bool] | None = None,
) -> PathSolution | None:
    """Joint configurations (rad) that put the end effector on each target pose (R), and between waypoints on the
    target path (`transition.follow`); None as soon as more than `max_unreached` waypoints are out of reach (a
    candidate path that cannot win is not finished). A waypoint's residuals are the largest over the motion from
    the previous waypoint into it: it is reached when the arm gets there along the path. A waypoint solved from
    fresh seeds (the first, and a recovery) keeps a configuration that `free` rejects (one in collision) only if
    no other reaches it: the first waypoint fixes the branch the whole path follows."""
    robot = solver.robot
    o = solver.options
    posture = robot.comfortable_q
    first_seeds = ([initial_q] if initial_q is not None else []) + [posture, robot.mid_range]
    first = solver.solve_with_restarts(
        targets[0],
        first_seeds,
        rng,
        FIRST_RESTARTS,
        candidates=FIRST_CANDIDATES,
        good_margin=FIRST_GOOD_MARGIN,
        accept=free,
    )
    solutions = [first]
    knots, path = [0.0], [first.q]
    unreached = int(not first.reached)
    q, velocity = first.q, np.zeros_like(first.q)
    for k, target in enumerate(targets[1:], start=1):
        if max_unreached is not None and unreached > max_unreached:
            return None
        start = time.perf_counter()
        # Seed from the previous solution moved on by the last step: the path is smooth at video rate, so the
        # prediction is usually within tolerance of the next solution and one iteration converges.
        sol = solver.solve(target, q + velocity, posture, max_iterations=WARM_ITERATIONS)
        if not sol.reached:
            # The warm start can be trapped by a limit: a fresh seed may reach the pose. Keep the warm result
            # unless another seed actually reaches it, so an unreachable stretch stays continuous.
            retry = solver.solve_with_restarts(target, [posture], rng, RECOVERY_RESTARTS, accept=free)
            iterations = sol.iterations + retry.iterations
            sol = (retry if retry.reached else sol)._replace(iterations=iterations)
        previous = solutions[-1]
        ends = (max(previous.position_error, sol.position_error), max(previous.rotation_error, sol.rotation_error))
        step = follow(solver, targets[k - 1], q, target, sol.q, ends, WARM_ITERATIONS)
        position_error = max(sol.position_error, step.position_error)
        rotation_error = max(sol.rotation_error, step.rotation_error)
        sol = sol._replace(
            position_error=position_error,
            rotation_error=rotation_error,
            reached=position_error <= o.position_tolerance and rotation_error <= o.rotation_tolerance,
            iterations=sol.iterations + step.iterations,
            solve_time_ms=(time.perf_counter() - start) * 1e3,
        )
        solutions.append(sol)
        knots += [k - 1 + f for f in step.fractions]
        path += step.q
        unreached += not sol.reached
        velocity = sol.q - q if sol.reached else np.zeros_like(q)
        q = sol.q
    if max_unreached is not None and unreached > max_unreached:
        return None
    return PathSolution(
        q=np.array([s.q for s in solutions]), solutions=solutions, knots=np.array(knots), path=np.array(path)
    )


def solve_best_path(
    solver: DampedLeastSquaresIK,
    candidates: Iterable[AlignedPath],
    seed: int,
    initial_q: np.ndarray | None = None,
    free: Callable[[np.ndarray], bool] | None = None,
) -> tuple[AlignedPath, PathSolution]:
    """The first candidate path that reaches every waypoint and is clear (`free` at every configuration and along
    the motion between them, `_clear`; every path without `free`), else the clear one that reaches the most, else
    the one that reaches the most: commands that collide fail however much of the path they reach, those that
    reach most of it may succeed.
    Candidates are taken one at a time (a lazy iterable aligns only those tried). Each is solved with a fresh
    generator seeded with `seed`, so the kept solution is the one its targets get when solved alone (a request
    carrying that calibration gets the same commands)."""
    best: tuple[AlignedPath, PathSolution] | None = None
    best_rank = (False, -1)  # (clear, waypoints reached) of the best so far
    for candidate in candidates:
        # Behind a clear best, a candidate that cannot reach more waypoints is not finished.
        bound = len(best[1].solutions) - best_rank[1] - 1 if best is not None and best_rank[0] else None
        rng = np.random.default_rng(seed)
        path = solve_path(solver, candidate.targets, rng, initial_q, max_unreached=bound, free=free)
        if path is None:
            continue
        rank = (free is None or _clear(path.path, free), sum(s.reached for s in path.solutions))
        if rank > best_rank:
            best, best_rank = (candidate, path), rank
            if rank == (True, len(path.solutions)):
                break
    if best is None:
        raise ValueError("solve_best_path needs at least one candidate")
    return best


def _clear(path: np.ndarray, free: Callable[[np.ndarray], bool]) -> bool:
    """Whether the configurations (M, nq) and the joint-linear motion between them are `free` (CLEAR_STEP)."""
    if not free(path[0]):
        return False
    for a, b in zip(path[:-1], path[1:]):
        steps = max(1, math.ceil(float(np.abs(b - a).max()) / CLEAR_STEP))
        if not all(free(a + (b - a) * (i / steps)) for i in range(1, steps + 1)):
            return False
    return True
