"""The executor's entry point: hand trajectory (C0) -> robot commands, in six steps.

    commands = execute(ExecutionRequest(trajectory=..., robot="franka_panda"))

Models load on first use and stay cached for the process (`services.executor.model.load_robot`); call
`warm_up()` at worker start to pay that cost before the first job.
"""

from collections.abc import Iterator

import numpy as np

from services.executor.alignment import AlignedPath, align, candidate_calibrations
from services.executor.body import load_body
from services.executor.collisions import CollisionChecker, collision_report
from services.executor.description import robot_description
from services.executor.end_effector import end_effector_commands
from services.executor.errors import ExecutionFailed, NotWithinLimits, WrongDimension
from services.executor.ik import DampedLeastSquaresIK
from services.executor.model import RobotModel, load_robot
from services.executor.path_ik import PATH_OPTIONS, PathSolution, solve_best_path
from services.executor.robots import PROFILES
from services.executor.timing import TimedTrajectory, retime
from shared.errors import InvalidInput
from shared.schemas.commands import (
    CollisionReport,
    DexterousCommands,
    ExecutionRequest,
    GripperCommands,
    IKReport,
    JointLimitReport,
    LimitsReport,
    RobotCommands,
    TrajectoryPoint,
    WaypointReport,
)

SEED = 0
"""Seed of the IK restarts: the same request gives the same commands."""


def warm_up() -> None:
    """Load every robot model now (worker start), so that no request pays for it."""
    for name in PROFILES:
        load_robot(name)
        load_body(name)


def execute(request: ExecutionRequest) -> RobotCommands:
    """Robot commands for a hand trajectory. Raises InvalidInput (422) for inputs that do not fit the robot, and
    ExecutionFailed (carrying the full commands document, status "failed") when too few waypoints are reached or
    a command point collides."""
    robot = load_robot(request.robot)
    initial_q = _check_initial_q(robot, request.initial_q)
    candidates = _align(robot, request)  # 1. alignment: the request's calibration or the default placements
    checker = _collision_checker(request)
    aligned, path = _solve_ik(robot, candidates, initial_q, checker)  # 2. IK, on the best placement
    timed = _retime(robot, aligned, path, initial_q)  # 3. timing
    end_effector = end_effector_commands(robot.profile, request.trajectory, timed.video_time)  # 4. end effector
    collisions = _check_collisions(request, checker, timed, end_effector)  # 5. self and table collisions
    commands = _document(robot, request, aligned, path, timed, end_effector, collisions)  # 6. output
    if commands.status == "failed":
        raise ExecutionFailed(commands.reason or "execution failed", commands)
    return commands


def _check_initial_q(robot: RobotModel, initial_q: list[float] | None) -> np.ndarray | None:
    if initial_q is None:
        return None
    q = np.asarray(initial_q, dtype=float)
    if q.shape != (robot.nq,):
        raise WrongDimension("initial_q", robot.nq, len(initial_q))
    for name, value, lo, hi in zip(robot.profile.joint_names, q, robot.lower, robot.upper):
        if not lo <= value <= hi:
            raise NotWithinLimits(name, float(value), float(lo), float(hi))
    return q


def _align(robot: RobotModel, request: ExecutionRequest) -> Iterator[AlignedPath]:
    trajectory, profile = request.trajectory, robot.profile
    if trajectory.hand not in profile.hand_sides:
        raise InvalidInput(
            f"{profile.name} follows a {' or '.join(profile.hand_sides)} hand, the trajectory is of a "
            f"{trajectory.hand} hand",
            hand=trajectory.hand,
            robot=profile.name,
        )
    # Lazy: the IK search usually stops at the first placement, and aligning all of them would cost more.
    return (
        align(trajectory, calibration, profile.wrist_to_ee)
        for calibration in candidate_calibrations(profile, trajectory, request.calibration)
    )


def _solve_ik(
    robot: RobotModel, candidates: Iterator[AlignedPath], initial_q: np.ndarray | None, checker: CollisionChecker
) -> tuple[AlignedPath, PathSolution]:
    # The search prefers IK branches and placements whose arm keeps clear with the end effector open (the commands
    # are checked again after timing, with the end effector's own commands): collision checks cost ~1 ms a
    # configuration.
    body = checker.body
    open_ee = body.open_command()

    def free(q: np.ndarray) -> bool:
        return not checker.check(body.configuration(q, open_ee)).collisions

    return solve_best_path(DampedLeastSquaresIK(robot, PATH_OPTIONS), candidates, SEED, initial_q, free)


def _retime(
    robot: RobotModel, aligned: AlignedPath, path: PathSolution, initial_q: np.ndarray | None
) -> TimedTrajectory:
    times = np.interp(path.knots, np.arange(len(aligned.times)), aligned.times)  # video time of every configuration
    return retime(path.path, times, robot.profile.control_hz, robot.max_velocity, robot.max_acceleration, initial_q)


def end_effector_array(end_effector: GripperCommands | DexterousCommands) -> np.ndarray:
    """Per point, the command RobotBody.configuration takes: (M, 1) widths or (M, 6) motor commands."""
    if isinstance(end_effector, GripperCommands):
        return np.asarray(end_effector.width, dtype=float)[:, None]
    return np.asarray(end_effector.commands, dtype=float)


def _collision_checker(request: ExecutionRequest) -> CollisionChecker:
    body = load_body(request.robot)
    return CollisionChecker(body, body.profile.table.height if request.table_height is None else request.table_height)


def _check_collisions(
    request: ExecutionRequest,
    checker: CollisionChecker,
    timed: TimedTrajectory,
    end_effector: GripperCommands | DexterousCommands,
) -> CollisionReport:
    body = checker.body
    configurations = np.array(
        [body.configuration(q, c) for q, c in zip(timed.positions, end_effector_array(end_effector))]
    )
    return collision_report(checker, configurations, "profile" if request.table_height is None else "request")


def _ik_report(aligned: AlignedPath, path: PathSolution, min_reached_fraction: float) -> IKReport:
    times = [s.solve_time_ms for s in path.solutions]
    return IKReport(
        solver="damped least squares CLIK (Pinocchio), warm-started",
        position_tolerance=PATH_OPTIONS.position_tolerance,
        rotation_tolerance=PATH_OPTIONS.rotation_tolerance,
        waypoints=[
            WaypointReport(
                frame=int(frame),
                video_time=float(t),
                position_error=s.position_error,
                rotation_error=s.rotation_error,
                reached=s.reached,
                iterations=s.iterations,
                solve_time_ms=s.solve_time_ms,
            )
            for frame, t, s in zip(aligned.frames, aligned.times, path.solutions)
        ],
        reached_fraction=path.reached_fraction,
        min_reached_fraction=min_reached_fraction,
        total_solve_time_ms=float(np.sum(times)),
        median_solve_time_ms=float(np.median(times)),
        max_solve_time_ms=float(np.max(times)),
    )


def _limits_report(robot: RobotModel, aligned: AlignedPath, timed: TimedTrajectory) -> LimitsReport:
    v = np.abs(timed.velocities).max(axis=0) / robot.max_velocity
    a = np.abs(timed.accelerations).max(axis=0) / robot.max_acceleration
    duration = float(timed.time_from_start[-1])
    video = float(aligned.times[-1] - aligned.times[0])
    return LimitsReport(
        joints=[
            JointLimitReport(
                joint=name,
                lower=float(robot.lower[i]),
                upper=float(robot.upper[i]),
                max_velocity=float(robot.max_velocity[i]),
                max_acceleration=float(robot.max_acceleration[i]),
                peak_velocity_fraction=float(v[i]),
                peak_acceleration_fraction=float(a[i]),
            )
            for i, name in enumerate(robot.profile.joint_names)
        ],
        peak_velocity_fraction=float(v.max()),
        peak_acceleration_fraction=float(a.max()),
        duration=duration,
        lead_in_duration=timed.lead_in_duration,
        video_duration=video,
        slowdown=(duration - timed.lead_in_duration) / video if video > 0 else 1.0,
    )


def _document(
    robot: RobotModel,
    request: ExecutionRequest,
    aligned: AlignedPath,
    path: PathSolution,
    timed: TimedTrajectory,
    end_effector: GripperCommands | DexterousCommands,
    collisions: CollisionReport,
) -> RobotCommands:
    reached = path.reached_fraction
    failed = reached < request.min_reached_fraction or collisions.colliding_points > 0
    reason = None
    if reached < request.min_reached_fraction:
        unreached = [int(f) for f, s in zip(aligned.frames, path.solutions) if not s.reached]
        reason = (
            f"only {reached:.1%} of the waypoints are within reach of {robot.profile.name} (at least "
            f"{request.min_reached_fraction:.1%} needed); unreached frames: {_ranges(unreached)}"
        )
    elif collisions.colliding_points:
        reason = _collision_reason(collisions)
    if reason is not None and request.calibration is None:
        reason += "; this was the best of the profile's default camera placements, a calibration may do better"
    return RobotCommands(
        robot=request.robot,
        description=robot_description(robot),
        status="failed" if failed else "succeeded",
        reason=reason,
        control_hz=robot.profile.control_hz,
        joint_names=list(robot.profile.joint_names),
        points=[
            TrajectoryPoint(
                time_from_start=float(t),
                positions=p.tolist(),
                velocities=v.tolist(),
                accelerations=a.tolist(),
                video_time=None if np.isnan(vt) else float(vt),
            )
            for t, p, v, a, vt in zip(
                timed.time_from_start, timed.positions, timed.velocities, timed.accelerations, timed.video_time
            )
        ],
        end_effector=end_effector,
        ik=_ik_report(aligned, path, request.min_reached_fraction),
        limits=_limits_report(robot, aligned, timed),
        calibration=aligned.calibration,
        calibration_source="request" if request.calibration is not None else "profile",
        collisions=collisions,
    )


def _collision_reason(collisions: CollisionReport) -> str:
    hits = [i for i, p in enumerate(collisions.points) if p.collisions]
    pairs = sorted({f"{c.a}/{c.b}" for i in hits for c in collisions.points[i].collisions})
    return (
        f"{len(hits)} of {len(collisions.points)} command points collide (closer than "
        f"{collisions.margin * 1000:g} mm): points {_ranges(hits)}; pairs {', '.join(pairs)}; closest "
        f"{collisions.min_distance * 1000:.1f} mm"
    )


def _ranges(frames: list[int]) -> str:
    """'3-7, 12' for [3, 4, 5, 6, 7, 12]."""
    runs: list[list[int]] = []
    for f in frames:
        if runs and f == runs[-1][1] + 1:
            runs[-1][1] = f
        else:
            runs.append([f, f])
    return ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in runs)
