"""Replay rendering benchmark, on one CPU core (Mesa's llvmpipe with one thread). Prints, per robot, the time to
draw one 832x480 frame of the commanded robot (pose the visuals, render RGBA, composite over the frame), median
and 90th percentile over a commanded path, next to the set-up time (meshes, GL context) and the load average.
Goal: <= 50 ms per frame.

    python bench/bench_replay.py [--frames 49]

Times are CPU time of this process (time.process_time; the renderer runs in this thread), pinned to one core;
the wall clock is printed beside them.
"""

import os

# One core: one llvmpipe rasteriser thread and one BLAS thread (set before Mesa or numpy load).
os.environ["LP_NUM_THREADS"] = "1"
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"
os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from services.executor.execute import execute
from services.executor.model import load_robot
from services.executor.replay import composite, configurations, renderer_for
from services.executor.visual_meshes import robot_meshes
from shared.schemas.commands import ExecutionRequest
from tests.executor.fk_trajectories import FPS, FRONT_CAMERA, joint_path, trajectory_from_poses, wrist_poses_c0

WIDTH, HEIGHT = 832, 480


def bench(robot_name: str, frames: int) -> None:
    robot = load_robot(robot_name)
    q = joint_path(robot, np.random.default_rng(7), frames, speed=1.0)
    trajectory = trajectory_from_poses(wrist_poses_c0(robot, q, FRONT_CAMERA))
    commands = execute(ExecutionRequest(trajectory=trajectory, robot=robot_name, calibration=FRONT_CAMERA))
    wall, cpu = time.perf_counter(), time.process_time()
    robot_meshes(robot_name)
    renderer = renderer_for(commands, trajectory.intrinsics, WIDTH, HEIGHT)
    setup_cpu, setup_wall = time.process_time() - cpu, time.perf_counter() - wall
    background = np.full((HEIGHT, WIDTH, 3), 90, dtype=np.uint8)
    qs = configurations(renderer.body, commands, np.arange(frames) / FPS)
    renderer.render(qs[0])  # the first frame compiles the shaders
    cpu_ms, wall_ms = [], []
    for qi in qs:
        wall, cpu = time.perf_counter(), time.process_time()
        composite(background, renderer.render(qi)[0])
        cpu_ms.append((time.process_time() - cpu) * 1e3)
        wall_ms.append((time.perf_counter() - wall) * 1e3)
    renderer.close()
    faces = sum(len(m.faces) for _, meshes in robot_meshes(robot_name) for m in meshes)
    p90 = statistics.quantiles(cpu_ms, n=10)[-1]
    print(
        f"{robot_name}: {WIDTH}x{HEIGHT}, {faces} triangles, {frames} frames: "
        f"{statistics.median(cpu_ms):.1f} ms median, {p90:.1f} ms p90 CPU per frame "
        f"(wall {statistics.median(wall_ms):.1f} ms median; goal 50 ms); set-up {setup_cpu:.2f} s CPU "
        f"({setup_wall:.2f} s wall)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=49)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}; one core, llvmpipe LP_NUM_THREADS=1")
    for name in ("franka_panda", "g1_inspire"):
        bench(name, args.frames)


if __name__ == "__main__":
    main()
