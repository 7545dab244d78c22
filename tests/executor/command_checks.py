"""Checks of a commands document against its robot and its trajectory, shared by the executor's tests."""

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation, Slerp

from services.executor.alignment import align
from services.executor.model import RobotModel
from services.executor.timing import limit_ratios
from shared.schemas.commands import RobotCommands
from shared.schemas.trajectory import HandTrajectory

TOL = 1e-9
# Between two video frames the joint path is linear and the target path linear/slerp in Cartesian space; the two
# part by up to ~1 mm where the arm moves fast in its null space. Points on a frame's time must match exactly.
INTERPOLATION_SLACK = (2e-3, 2e-2)  # m, rad


def check_limits(robot: RobotModel, commands: RobotCommands, initial_q: np.ndarray | None) -> None:
    """Every point within the position, velocity and acceleration limits, at rest at both ends, from initial_q."""
    dt = 1 / commands.control_hz
    q = np.array([p.positions for p in commands.points])
    v = np.array([p.velocities for p in commands.points])
    a = np.array([p.accelerations for p in commands.points])
    t = np.array([p.time_from_start for p in commands.points])
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(v)) and np.all(np.isfinite(a))
    assert np.all(np.diff(t) > 0)
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
    assert np.all(np.abs(v) <= robot.max_velocity + TOL) and np.all(np.abs(a) <= robot.max_acceleration + TOL)
    rv, ra = limit_ratios(q, dt, robot.max_velocity, robot.max_acceleration)  # recomputed from the positions
    assert rv.max() <= 1 + TOL and ra.max() <= 1 + TOL
    assert not v[0].any() and not v[-1].any()
    if initial_q is not None:
        assert q[0].tolist() == initial_q.tolist()
    assert commands.limits.peak_velocity_fraction == pytest.approx(np.max(np.abs(v) / robot.max_velocity))
    assert commands.limits.peak_velocity_fraction <= 1 + TOL and commands.limits.peak_acceleration_fraction <= 1 + TOL
    ee = commands.end_effector
    assert len(ee.width if ee.kind == "parallel_gripper" else ee.commands) == len(commands.points)


def check_follows_aligned_path(robot: RobotModel, trajectory: HandTrajectory, commands: RobotCommands) -> None:
    """The forward kinematics of every point follow the trajectory aligned with the calibration the commands
    report, within the residuals the IK report gives for the frames around the point (plus the interpolation
    slack between frames), and the wrist the commands put in R is the aligned wrist on every point at a
    frame's time."""
    aligned = align(trajectory, commands.calibration, robot.profile.wrist_to_ee)
    times = aligned.times
    slerp = Slerp(times, Rotation.from_matrix([t.rotation for t in aligned.targets]))
    positions = np.array([t.translation for t in aligned.targets])
    residuals = np.array([(w.position_error, w.rotation_error) for w in commands.ik.waypoints])
    reached = np.array([w.reached for w in commands.ik.waypoints])
    assert [w.frame for w in commands.ik.waypoints] == aligned.frames.tolist()
    wrist_from_ee = robot.profile.wrist_to_ee.inverse()
    lever = np.linalg.norm(robot.profile.wrist_to_ee.translation)
    for point in commands.points:
        pose = robot.ee_pose(np.array(point.positions))
        k = min(int(np.searchsorted(times, point.video_time, side="right")) - 1, len(times) - 2)
        w = (point.video_time - times[k]) / (times[k + 1] - times[k])
        target = pin.SE3(slerp([point.video_time]).as_matrix()[0], (1 - w) * positions[k] + w * positions[k + 1])
        error = pose.actInv(target)
        allowed = residuals[k : k + 2].max(axis=0)
        exact = w in (0.0, 1.0)
        slack = (1e-9, 1e-9) if exact else INTERPOLATION_SLACK
        assert np.linalg.norm(error.translation) <= allowed[0] + slack[0]
        # Between two frames the robot missed (their best reachable poses, rotation residuals up to pi) the
        # residual's angle has no bound from its ends': it wraps at pi.
        if exact or reached[k : k + 2].all():
            assert np.linalg.norm(pin.log3(error.rotation)) <= allowed[1] + slack[1]
        if exact:
            # The wrist (palm frame) the commands put in R is the aligned wrist of the trajectory, up to the
            # residual (a rotation residual moves the wrist by at most angle x lever arm).
            frame = k + int(w)
            wrist = pose * wrist_from_ee
            wrist_error = np.linalg.norm(wrist.translation - aligned.wrist_positions[frame])
            assert wrist_error <= residuals[frame, 0] + lever * residuals[frame, 1] + 1e-9
    assert commands.points[0].video_time == 0.0 and commands.points[-1].video_time == times[-1]
