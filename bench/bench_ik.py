"""IK benchmark of the executor, on one CPU core. Prints:

(a) Franka Panda, 1,000 random reachable poses (forward kinematics of uniform random configurations), tolerance
    1 mm / 0.01 rad, mid-range seed then random restarts: success rate and median solve time of the executor's
    damped least-squares solver, next to pink (QP differential IK) with the daqp backend on the same poses and
    the same seeds (target >= 99.5%; TRAC-IK reaches 99.7%).
(b) Panda, a 49-waypoint trajectory (16 fps, forward kinematics of a smooth joint path) solved the way the
    executor does it (first waypoint with restarts, the rest warm-started, the motion between waypoints checked
    against the target path and split where it parts from it): total time (target < 10 ms).
(c) The same for the Unitree G1 right arm with the Inspire hand.

    python bench/bench_ik.py [--poses 1000] [--trajectories 20]

Times are CPU time of this process (time.process_time), pinned to one core: on a machine shared with other work
the wall clock also counts the time the core spent on others. The wall-clock figure of each section is printed
beside it with the load average.
"""

import os

# One core, one BLAS thread: the figures are per core, as the executor runs (set before numpy loads).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"
os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from services.executor.ik import DampedLeastSquaresIK, IKOptions
from services.executor.model import RobotModel, load_robot
from services.executor.path_ik import FIRST_RESTARTS, PATH_OPTIONS, solve_path

PINK_MAX_STEPS = 100  # QP steps per seed
PINK_RESTARTS = 5  # random seeds after the mid-range one (pink is ~10x slower per step)


def random_poses(robot: RobotModel, count: int, seed: int) -> list[pin.SE3]:
    rng = np.random.default_rng(seed)
    return [robot.ee_pose(rng.uniform(robot.lower, robot.upper)) for _ in range(count)]


clock = time.process_time


def bench_dls(robot: RobotModel, poses: list[pin.SE3]) -> tuple[float, float, float]:
    """Success rate, median and mean solve time (ms) from a mid-range seed with up to FIRST_RESTARTS restarts."""
    solver = DampedLeastSquaresIK(robot, IKOptions())
    rng = np.random.default_rng(1)
    times, reached = [], 0
    for pose in poses:
        start = clock()
        sol = solver.solve_with_restarts(pose, [robot.mid_range], rng, FIRST_RESTARTS)
        times.append((clock() - start) * 1e3)
        reached += sol.reached
    return reached / len(poses), statistics.median(times), statistics.fmean(times)


def bench_pink(robot: RobotModel, poses: list[pin.SE3]) -> tuple[float, float, float]:
    """The same with pink: a frame task (gain 1, dt 1 s: full steps) and a light posture task, joint position
    and velocity limits as inequality constraints, daqp solving each step's QP."""
    import pink
    from pink.tasks import FrameTask, PostureTask

    model = pin.Model(robot.model)  # pink annotates the model it is given; keep the cached one clean
    data = model.createData()
    ee = robot.profile.ee_frame
    frame_task = FrameTask(ee, position_cost=1.0, orientation_cost=1.0)
    posture_task = PostureTask(cost=1e-3)
    posture_task.set_target(robot.mid_range)
    tasks = [frame_task, posture_task]
    rng = np.random.default_rng(1)
    tolerance = IKOptions()
    times, reached = [], 0
    for pose in poses:
        frame_task.set_target(pose)
        start = clock()
        ok = False
        seeds = [robot.mid_range] + [rng.uniform(robot.lower, robot.upper) for _ in range(PINK_RESTARTS)]
        for seed in seeds:
            configuration = pink.Configuration(model, data, seed)
            for _ in range(PINK_MAX_STEPS):
                error = configuration.get_transform_frame_to_world(ee).actInv(pose)
                if (
                    np.linalg.norm(error.translation) <= tolerance.position_tolerance
                    and np.linalg.norm(pin.log3(error.rotation)) <= tolerance.rotation_tolerance
                ):
                    ok = True
                    break
                velocity = pink.solve_ik(configuration, tasks, 1.0, solver="daqp", safety_break=False)
                configuration.integrate_inplace(velocity, 1.0)
            if ok:
                break
        times.append((clock() - start) * 1e3)
        reached += ok
    return reached / len(poses), statistics.median(times), statistics.fmean(times)


def smooth_path(robot: RobotModel, rng: np.random.Generator, frames: int = 49) -> np.ndarray:
    """A smooth joint path at 16 fps in the middle of the limits, about 0.5 rad/s per joint."""
    centre = rng.uniform(
        robot.lower + 0.3 * (robot.upper - robot.lower), robot.upper - 0.3 * (robot.upper - robot.lower)
    )
    t = np.arange(frames) / 16.0
    phase = rng.uniform(0, 2 * np.pi, robot.nq)
    return np.clip(centre + 0.3 * np.sin(1.6 * t[:, None] + phase), robot.lower, robot.upper)


def bench_trajectory(robot: RobotModel, count: int) -> tuple[float, float, float, float]:
    """Median and worst total time (ms) of a 49-waypoint warm-started trajectory, the median time of its first
    waypoint (seeds, restarts, candidates) alone (ms), and the fraction of waypoints reached."""
    rng = np.random.default_rng(2)
    solver = DampedLeastSquaresIK(robot, PATH_OPTIONS)
    totals, first, reached = [], [], []
    for _ in range(count):
        targets = [robot.ee_pose(q) for q in smooth_path(robot, rng)]
        start = clock()
        path = solve_path(solver, targets[:1], np.random.default_rng(0))
        first.append((clock() - start) * 1e3)
        start = clock()
        path = solve_path(solver, targets, np.random.default_rng(0))
        totals.append((clock() - start) * 1e3)
        reached.append(path.reached_fraction)
    return statistics.median(totals), max(totals), statistics.median(first), statistics.fmean(reached)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--poses", type=int, default=1000)
    parser.add_argument("--trajectories", type=int, default=20)
    args = parser.parse_args(argv)

    panda, g1 = load_robot("franka_panda"), load_robot("g1_inspire")
    print(f"one core (cpu {sorted(os.sched_getaffinity(0))}), pinocchio {pin.__version__}, CPU time per solve")
    poses = random_poses(panda, args.poses, seed=0)
    print(
        f"(a) Panda {args.poses} random reachable poses, 1 mm / 0.01 rad, mid-range seed + up to "
        f"{FIRST_RESTARTS} restarts"
    )
    wall = _wall()
    rate, median, mean = bench_dls(panda, poses)
    print(
        f"    DLS (executor)   success {rate:7.2%}  median {median:6.3f} ms  mean {mean:6.3f} ms"
        f"   target >= 99.50%: {'ok' if rate >= 0.995 else 'MISSED'}   {wall()}"
    )
    wall = _wall()
    rate, median, mean = bench_pink(panda, poses)
    print(
        f"    pink + daqp      success {rate:7.2%}  median {median:6.3f} ms  mean {mean:6.3f} ms"
        f"   (<= {PINK_MAX_STEPS} QP steps per seed, up to {PINK_RESTARTS} restarts)   {wall()}"
    )
    for label, robot in (("(b) Panda", panda), ("(c) G1   ", g1)):
        wall = _wall()
        median, worst, first, reached = bench_trajectory(robot, args.trajectories)
        print(
            f"{label} 49-waypoint warm-started trajectory ({args.trajectories} runs): total median "
            f"{median:5.2f} ms, worst {worst:5.2f} ms (first waypoint {first:4.2f} ms), reached {reached:.1%}"
            f"   target < 10 ms: {'ok' if median < 10 else 'MISSED'}   {wall()}"
        )
    return 0


def _wall():
    """A closure that reports the wall time since it was made and the load average."""
    start = time.perf_counter()
    return lambda: f"[wall {time.perf_counter() - start:.1f} s, load {os.getloadavg()[0]:.1f}]"


if __name__ == "__main__":
    sys.exit(main())
