"""Step 2: the damped least-squares solver and the warm-started path IK, on the real models."""

from collections.abc import Callable

import numpy as np
import pinocchio as pin
import pytest

from services.executor.alignment import AlignedPath
from services.executor.ik import DampedLeastSquaresIK, IKOptions
from services.executor.model import load_robot
from services.executor.path_ik import PATH_OPTIONS, _clear, solve_best_path, solve_path
from services.executor.robots import PROFILES
from shared.schemas.common import Calibration
from tests.executor.fk_trajectories import collides, joint_path

ROBOTS = sorted(PROFILES)


def _residuals(robot, q: np.ndarray, target: pin.SE3) -> tuple[float, float]:
    error = robot.ee_pose(q).actInv(target)
    return float(np.linalg.norm(error.translation)), float(np.linalg.norm(pin.log3(error.rotation)))


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_reaches_forward_kinematics_targets_within_limits(robot_name: str) -> None:
    robot = load_robot(robot_name)
    solver = DampedLeastSquaresIK(robot)
    rng = np.random.default_rng(0)
    reached = 0
    for _ in range(40):
        target = robot.ee_pose(rng.uniform(robot.lower, robot.upper))
        sol = solver.solve_with_restarts(target, [robot.mid_range], rng, restarts=30)
        assert np.all(sol.q >= robot.lower) and np.all(sol.q <= robot.upper)
        p, r = _residuals(robot, sol.q, target)
        assert p == pytest.approx(sol.position_error, abs=1e-9) and r == pytest.approx(sol.rotation_error, abs=1e-9)
        reached += sol.reached
        if sol.reached:
            assert p <= 1e-3 and r <= 1e-2
    assert reached >= 39


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_unreachable_target_returns_the_best_pose_within_limits(robot_name: str) -> None:
    robot = load_robot(robot_name)
    solver = DampedLeastSquaresIK(robot)
    target = pin.SE3(np.eye(3), np.array([3.0, 0.0, 0.5]))  # metres beyond either arm
    seed = robot.comfortable_q
    sol = solver.solve(target, seed)
    assert not sol.reached
    assert np.all(sol.q >= robot.lower) and np.all(sol.q <= robot.upper)
    # The best pose is closer than where the arm started, and the reported residual is the true one.
    start_error, _ = _residuals(robot, seed, target)
    p, r = _residuals(robot, sol.q, target)
    assert p == pytest.approx(sol.position_error, abs=1e-9) and r == pytest.approx(sol.rotation_error, abs=1e-9)
    assert p < start_error - 0.05


def test_posture_term_pulls_the_redundant_joint_toward_the_posture() -> None:
    robot = load_robot("franka_panda")
    target = robot.ee_pose(robot.comfortable_q)
    seed = robot.comfortable_q + np.array([0.4, 0.0, -0.4, 0.0, 0.0, 0.0, 0.0])
    with_posture = DampedLeastSquaresIK(robot, IKOptions(convergence_factor=0.01, posture_gain=0.2))
    without = DampedLeastSquaresIK(robot, IKOptions(convergence_factor=0.01, posture_gain=0.0))
    a = with_posture.solve(target, seed, robot.comfortable_q, max_iterations=200)
    b = without.solve(target, seed, robot.comfortable_q, max_iterations=200)
    assert a.reached and b.reached
    assert np.linalg.norm(a.q - robot.comfortable_q) < np.linalg.norm(b.q - robot.comfortable_q)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_path_is_warm_started_and_continuous(robot_name: str) -> None:
    robot = load_robot(robot_name)
    rng = np.random.default_rng(5)
    q_true = joint_path(robot, rng, 49)
    targets = [robot.ee_pose(q) for q in q_true]
    path = solve_path(DampedLeastSquaresIK(robot, PATH_OPTIONS), targets, np.random.default_rng(0))
    assert path.reached_fraction == 1.0
    assert all(s.iterations <= 10 for s in path.solutions[1:])  # warm starts converge in a few iterations
    # No branch switches: consecutive solutions stay close, as the true path does.
    assert np.abs(np.diff(path.q, axis=0)).max() < 0.3
    for q, target, sol in zip(path.q, targets, path.solutions):
        p, r = _residuals(robot, q, target)
        assert p <= PATH_OPTIONS.position_tolerance and r <= PATH_OPTIONS.rotation_tolerance
        assert p == pytest.approx(sol.position_error, abs=1e-9)


def test_path_flags_unreachable_waypoints_and_keeps_going() -> None:
    robot = load_robot("franka_panda")
    rng = np.random.default_rng(2)
    targets = [robot.ee_pose(q) for q in joint_path(robot, rng, 12)]
    far = pin.SE3(np.eye(3), np.array([2.0, 0.0, 0.5]))
    targets[4:7] = [far, far, far]
    path = solve_path(DampedLeastSquaresIK(robot, PATH_OPTIONS), targets, rng)
    assert [s.reached for s in path.solutions] == [True] * 4 + [False] * 3 + [True] * 5
    assert path.reached_fraction == pytest.approx(9 / 12)
    assert np.all(path.q >= robot.lower) and np.all(path.q <= robot.upper)


# Collision-free configurations whose end-effector pose the plain first-waypoint search solves on a colliding
# branch (found among 300 random poses of each arm: 3 of the Panda's, 9 of the G1's); the arm starting there
# collided through a plan's first command points.
COLLIDING_FIRST_BRANCH = {
    "franka_panda": [
        [2.8031, -1.7531, -0.7774, -2.8964, 0.8113, 0.1579, -2.5009],
        [-0.8044, 0.1894, 2.4683, -3.0656, -1.9569, 2.6977, -0.6115],
        [-2.7822, -0.7448, 1.6267, -3.0112, -1.9412, 1.1549, 0.1855],
    ],
    "g1_inspire": [
        [1.2293, 0.7476, -2.5255, -0.538, -1.5706, -0.4751, -0.4641],
        [2.4769, 0.5517, 0.2854, 0.097, 0.1183, -1.6016, -1.1924],
        [0.0511, 0.0445, -1.8792, 1.7436, 0.693, -1.2814, -1.2214],
        [0.2184, -0.5614, 0.4079, -0.3045, 1.0196, -1.2544, -1.5895],
    ],
}


def _free(robot_name: str) -> Callable[[np.ndarray], bool]:
    """Whether a configuration of the arm, end effector open, is clear of collisions (itself and the table)."""
    robot = load_robot(robot_name)
    return lambda q: not collides(robot, q[None])


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_first_waypoint_is_solved_on_a_collision_free_branch(robot_name: str) -> None:
    robot, free = load_robot(robot_name), _free(robot_name)
    solver = DampedLeastSquaresIK(robot, PATH_OPTIONS)
    plain_collides = 0
    for q0 in COLLIDING_FIRST_BRANCH[robot_name]:
        assert free(np.array(q0))
        targets = [robot.ee_pose(np.array(q0))]
        plain = solve_path(solver, targets, np.random.default_rng(0))
        path = solve_path(solver, targets, np.random.default_rng(0), free=free)
        assert plain is not None and path is not None
        plain_collides += plain.solutions[0].reached and not free(plain.q[0])
        assert path.solutions[0].reached and free(path.q[0])
    assert plain_collides >= 1  # the poses are ones a search that ignores collisions gets wrong


def _candidate(targets: list[pin.SE3]) -> AlignedPath:
    n = len(targets)
    identity = Calibration(rotation=np.eye(3).tolist(), translation=[0.0, 0.0, 0.0])
    positions = np.array([t.translation for t in targets])
    rotations = np.array([t.rotation for t in targets])
    return AlignedPath(np.arange(n), np.arange(n) / 16, positions, rotations, targets, identity)


def test_a_clear_path_is_kept_over_one_that_reaches_more_and_collides() -> None:
    robot, free = load_robot("franka_panda"), _free("franka_panda")
    # The hand inside the base (link 0 and link 1, whichever way joint 1 turns): every solution collides.
    inside = robot.ee_pose(np.array([-2.84, 1.001, -0.672, -2.752, 0.271, 1.377, 0.613]))
    colliding = _candidate([inside] * 12)
    targets = [robot.ee_pose(q) for q in joint_path(robot, np.random.default_rng(2), 12)]
    targets[5] = pin.SE3(np.eye(3), np.array([2.0, 0.0, 0.5]))  # out of reach: 11 of 12 reached
    clear = _candidate(targets)
    solver = DampedLeastSquaresIK(robot, PATH_OPTIONS)
    for candidates in ([colliding, clear], [clear, colliding]):
        kept, path = solve_best_path(solver, candidates, 0, free=free)
        assert kept is clear and path.reached_fraction == pytest.approx(11 / 12)
        assert all(free(q) for q in path.path)
    kept, path = solve_best_path(solver, [clear, colliding], 0)  # without `free` every path counts as clear
    assert kept is colliding and path.reached_fraction == 1.0


def test_a_path_whose_motion_between_two_configurations_collides_is_not_clear() -> None:
    """A collision that the arm sweeps through between two configurations of the IK path (a change of branch moves
    a joint by radians in one step) counts, as the command points sample it: a band of joint 1's range that two
    configurations straddle and none lies in."""
    robot = load_robot("franka_panda")
    a = robot.comfortable_q.copy()
    b = a + np.r_[1.0, np.zeros(robot.nq - 1)]

    def free(q: np.ndarray) -> bool:
        return abs(q[0] - (a[0] + 0.5)) > 0.1

    assert free(a) and free(b)
    assert not _clear(np.array([a, b]), free)
    assert _clear(np.array([a, a + 0.3 * (b - a)]), free)
