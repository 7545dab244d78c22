"""Damped least-squares closed-loop IK (CLIK) on Pinocchio, for one end-effector pose.

Each iteration: forward kinematics and the frame Jacobian in the end-effector frame, the pose error
e = log6(oMf^-1 oMd), the Gauss-Newton step J^T (J J^T + lambda I)^-1 e with a damping that grows with the error
(Levenberg-Marquardt), a null-space pull toward the comfortable posture, then a projection onto the position
limits. A joint that sits on a limit and is pushed further out is dropped from the Jacobian for that step, so the
other joints take over instead of the step being wasted against the limit.
"""

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import NamedTuple

import eigenpy
import numpy as np
import pinocchio as pin

from services.executor.model import RobotModel

LOCAL = pin.ReferenceFrame.LOCAL


@dataclass(frozen=True)
class IKOptions:
    position_tolerance: float = 1e-3  # m: a waypoint is reached within this and rotation_tolerance
    rotation_tolerance: float = 1e-2  # rad
    # Iterations stop earlier than the reach tolerances when asked to (trajectories converge further, so that
    # consecutive solutions do not stay put until the error crosses the tolerance, a visible stair-step).
    convergence_factor: float = 1.0
    max_iterations: int = 60
    stall_iterations: int = 8  # give up a seed when the error has not dropped 10% for this many iterations
    damping: float = 1e-6  # lambda = damping + error_damping |e|^2
    error_damping: float = 1e-3
    max_step: float = 0.5  # rad, largest joint-space step (Euclidean norm) in one iteration
    posture_gain: float = 0.05  # fraction of the distance to the posture closed per iteration, in the null space


class IKSolution(NamedTuple):
    q: np.ndarray  # rad
    position_error: float  # m
    rotation_error: float  # rad
    reached: bool
    iterations: int
    solve_time_ms: float


class DampedLeastSquaresIK:
    """IK for one robot. Holds its own Pinocchio Data: one instance per thread."""

    def __init__(self, robot: RobotModel, options: IKOptions | None = None) -> None:
        self.robot = robot
        self.options = options or IKOptions()
        self.model = robot.model
        self.data = robot.model.createData()
        self._eye6 = np.eye(6)
        # Rotation error weighted so that the tolerances count alike when ranking poses (1 mm ~ 0.01 rad).
        o = self.options
        self._rotation_weight = o.position_tolerance / o.rotation_tolerance

    def cost(self, position_error: float, rotation_error: float) -> float:
        """Scalar pose error (m) used to rank candidate solutions."""
        return position_error + self._rotation_weight * rotation_error

    def solve(
        self,
        target: pin.SE3,
        seed: np.ndarray,
        posture: np.ndarray | None = None,
        max_iterations: int | None = None,
    ) -> IKSolution:
        """Solve from one seed. Returns the reached configuration, or the lowest-error one met on the way."""
        start = time.perf_counter()
        o = self.options
        model, data, fid = self.model, self.data, self.robot.ee_frame_id
        lower, upper = self.robot.lower, self.robot.upper
        eye6, llt = self._eye6, eigenpy.LLT
        ptol, rtol = o.position_tolerance, o.rotation_tolerance
        ctol_p, ctol_r = ptol * o.convergence_factor, rtol * o.convergence_factor
        iterations = o.max_iterations if max_iterations is None else max_iterations
        gain = o.posture_gain if posture is not None else 0.0

        q = np.minimum(np.maximum(np.array(seed, dtype=float), lower), upper)
        best_q, best_cost, best_p, best_r = q.copy(), math.inf, math.inf, math.inf
        progress_cost, progress_it = math.inf, 0
        max_step2 = o.max_step**2
        # Small-vector arithmetic is done on Python floats (tolist) and reductions with count_nonzero/dot:
        # numpy's per-call overhead, not the maths, dominates a 7-joint iteration.
        it = 0
        for it in range(iterations + 1):
            pin.computeJointJacobians(model, data, q)
            i_m_d = pin.updateFramePlacement(model, data, fid).actInv(target)
            err = pin.log6(i_m_d).vector
            e = err.tolist()
            pe = math.hypot(*i_m_d.translation.tolist())
            re = math.hypot(e[3], e[4], e[5])
            cost = pe + self._rotation_weight * re
            if cost < best_cost:
                best_q[:], best_cost, best_p, best_r = q, cost, pe, re
            if (pe <= ctol_p and re <= ctol_r) or it == iterations:
                break
            if cost < 0.9 * progress_cost:
                progress_cost, progress_it = cost, it
            elif it - progress_it > o.stall_iterations:
                break
            jac = pin.Jlog6(i_m_d.inverse()) @ pin.getFrameJacobian(model, data, fid, LOCAL)
            lam_eye = (
                o.damping + o.error_damping * (e[0] ** 2 + e[1] ** 2 + e[2] ** 2 + e[3] ** 2 + e[4] ** 2 + e[5] ** 2)
            ) * eye6
            # Task step J^T A^-1 e plus the posture pull projected on the null space, g (z - J^T A^-1 J z),
            # folded into one solve: J^T A^-1 (e - g J z) + g z.
            if gain:
                z = posture - q
                rhs = err - gain * (jac @ z)
            factor = llt(jac @ jac.T + lam_eye)
            dq = jac.T @ factor.solve(rhs if gain else err)
            if gain:
                dq += gain * z
            qn = q + dq
            if np.count_nonzero((qn < lower) | (qn > upper)):
                blocked = ((q <= lower) & (dq < 0)) | ((q >= upper) & (dq > 0))
                if np.count_nonzero(blocked):
                    jac[:, blocked] = 0.0
                    factor = llt(jac @ jac.T + lam_eye)
                    dq = jac.T @ factor.solve(rhs if gain else err)
                    if gain:
                        dq += gain * z
            step2 = dq.dot(dq)
            if step2 > max_step2:
                dq *= o.max_step / math.sqrt(step2)
            q += dq
            np.maximum(q, lower, out=q)
            np.minimum(q, upper, out=q)
        reached = best_p <= ptol and best_r <= rtol
        elapsed = (time.perf_counter() - start) * 1e3
        return IKSolution(best_q, best_p, best_r, reached, it, elapsed)

    def limit_margin(self, q: np.ndarray) -> float:
        """Distance of q to its nearest position limit, as a fraction of that joint's range (0 on a limit)."""
        lower, upper = self.robot.lower, self.robot.upper
        return float(np.min(np.minimum(q - lower, upper - q) / (upper - lower)))

    def solve_with_restarts(
        self,
        target: pin.SE3,
        seeds: Iterable[np.ndarray],
        rng: np.random.Generator,
        restarts: int,
        posture: np.ndarray | None = None,
        candidates: int = 1,
        good_margin: float = 0.0,
        accept: Callable[[np.ndarray], bool] | None = None,
    ) -> IKSolution:
        """Try `seeds` in order, then up to `restarts` uniform random seeds within the limits, until a solution
        reaches the target at least `good_margin` from every limit (see `limit_margin`) or `candidates` reach
        it; return the reached one farthest from the limits (a solution on a limit leaves the next waypoints
        little room), else the lowest-error one. A reached solution that `accept` rejects (one in collision, say)
        does not end the search and is returned only when no accepted one reaches the target. Iterations and time
        add up over the tries."""
        start = time.perf_counter()
        best: IKSolution | None = None
        reached: list[IKSolution] = []
        rejected: list[IKSolution] = []
        iterations = 0

        def tries() -> Iterable[np.ndarray]:
            yield from seeds
            for _ in range(restarts):
                yield rng.uniform(self.robot.lower, self.robot.upper)

        for seed in tries():
            sol = self.solve(target, seed, posture)
            iterations += sol.iterations
            if sol.reached and accept is not None and not accept(sol.q):
                rejected.append(sol)
            elif sol.reached:
                reached.append(sol)
                if len(reached) >= candidates or self.limit_margin(sol.q) >= good_margin:
                    break
            elif best is None or self.cost(sol.position_error, sol.rotation_error) < self.cost(
                best.position_error, best.rotation_error
            ):
                best = sol
        if reached or rejected:
            best = max(reached or rejected, key=lambda sol: self.limit_margin(sol.q))
        if best is None:
            raise ValueError("solve_with_restarts needs at least one seed or restart")
        elapsed = (time.perf_counter() - start) * 1e3
        return best._replace(iterations=iterations, solve_time_ms=elapsed)
