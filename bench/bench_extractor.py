"""Extractor accuracy on two independently made test hands, and its speed on one core.

The stub planner's hand (tests/extractor/stub_stages.py: what the extractor was developed on) and the mesh hand
(tests/mesh_hand: another model, proportions, appearance, camera pans; nothing was tuned on it). For each hand,
SEEDS videos of a 50th-percentile hand (stage 1 of each seed: reach, grasp, lift; stage 2 too for every fifth seed:
place, release, retreat), and for the mesh hand also SIZE_SEEDS videos each of a 5th and a 95th percentile hand.
Each video is observed once by MediaPipe and reconstructed with its true intrinsics, with and without the first
frame's depth. Prints issue 10's figures next to their bounds:

- detection and measured fraction over the frames where the hand is fully in view;
- true intrinsics: median wrist position, displacement-from-first-frame and rotation errors; the 5th and 95th
  percentile hands separately (their displacement error bound is 2 cm);
- with the first frame's depth: median wrist position error, for every hand size;
- grasp event offsets, robot fingertip direction error;
- the same position, displacement and first-frame-depth errors with MediaPipe's keypoints replaced by the truth's
  own, projected: the error the hand model alone leaves (its proportions against the test hand's), which no
  better landmark can take out;
- whole extraction of one 49-frame 832x480 stage in frames/s on one core, and the time per frame of each of
  its steps (decoding, MediaPipe, background tracking, reconstruction).

    OMP_NUM_THREADS=1 taskset -c 0 python bench/bench_extractor.py [SEEDS] [SIZE_SEEDS]
"""

import os
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import cv2
import numpy as np

from services.extractor.evaluation import Figures, figures, in_view, true_pixels
from services.extractor.keypoints import HandTrack
from services.extractor.lifting import decode_depth_png
from services.extractor.pipeline import Extractor, Observation
from shared.errors import StageFailed
from shared.schemas.stage import HandTruth
from shared.schemas.trajectory import HandTrajectory
from shared.settings import get_settings
from shared.video import decode_frames
from tests.extractor.stub_stages import StubStage, make_stages
from tests.mesh_hand.stages import make_mesh_stages

SPEED_RUNS = 3


def row(name: str, value: float, unit: str, bound: str = "") -> None:
    print(f"  {name:<58} {value:9.3f} {unit:<8} {bound}")


def truth_observation(obs: Observation, truth: HandTruth) -> Observation:
    """`obs` with MediaPipe's track replaced by the truth's keypoints, projected, in every frame where the hand is
    fully in view (its world landmarks: the true keypoints about their centre, in camera axes, as MediaPipe's)."""
    points = np.array([f.keypoints_cam for f in truth.frames])
    uv = true_pixels(truth)
    seen = in_view(truth)
    uv[~seen] = np.nan
    world = np.where(seen[:, None, None], points - points.mean(axis=1, keepdims=True), np.nan)
    track = HandTrack(uv=uv, world=world, confidence=seen.astype(float), detected=seen, landmarker_s=0.0)
    return replace(obs, track=track)


def measure(extractor: Extractor, stages: list[StubStage]) -> tuple[Figures, Figures]:
    """The figures of MediaPipe's keypoints, and of the truth's own (truth_observation)."""
    truths, failed = [], []
    docs: dict[str, list[HandTrajectory]] = {"mediapipe": [], "mediapipe depth": [], "truth": [], "truth depth": []}
    for stage in stages:
        frames = decode_frames(stage.video)
        try:
            obs = extractor.observe(frames, stage.truth.fps, "right")
        except StageFailed:
            failed.append(stage.truth)
            continue
        depth = decode_depth_png(stage.depth_png, (obs.height, obs.width))
        truths.append(stage.truth)
        for name, seen in (("mediapipe", obs), ("truth", truth_observation(obs, stage.truth))):
            docs[name].append(extractor.reconstruct(seen, stage.truth.intrinsics, "request"))
            docs[f"{name} depth"].append(extractor.reconstruct(seen, stage.truth.intrinsics, "request", depth))
    return (
        figures(truths, docs["mediapipe"], docs["mediapipe depth"], extractor.retargeter, failed),
        figures(truths, docs["truth"], docs["truth depth"], extractor.retargeter),
    )


def report(name: str, measured: tuple[Figures, Figures], displacement_bound: str, full: bool) -> None:
    f, oracle = measured
    found = [o for o in f.event_offsets if o is not None]
    print(f"{name}:" + (f" ({f.failed_videos} videos without a hand MediaPipe found)" if f.failed_videos else ""))
    row("hand detected (fully in view)", 100 * f.detected, "%", ">= 95")
    row("frames measured (fully in view)", 100 * f.measured, "%", ">= 90")
    row("true intrinsics: median wrist position error", 100 * f.position_m, "cm", "<= 2.5" if full else "(reported)")
    row("true intrinsics: median displacement error", 100 * f.displacement_m, "cm", displacement_bound)
    row("true intrinsics: median wrist rotation error", f.rotation_deg, "deg", "<= 15")
    assert f.depth_position_m is not None
    row("first-frame depth: median wrist position error", 100 * f.depth_position_m, "cm", "<= 1.5")
    if full:
        row("grasp events found", len(found), f"of {len(f.event_offsets)}", "all")
        row("grasp events: largest offset", max((abs(o) for o in found), default=float("nan")), "frames", "<= 2")
        row("grasp events: extra", f.extra_events, "", "0")
        row("robot fingertip direction error (median)", f.fingertip_deg, "deg", "<= 15")
    assert oracle.depth_position_m is not None
    print("  the same with the truth's own 2D keypoints for MediaPipe's (the hand model's share of the error):")
    row("true intrinsics: median wrist position error", 100 * oracle.position_m, "cm")
    row("true intrinsics: median displacement error", 100 * oracle.displacement_m, "cm")
    row("first-frame depth: median wrist position error", 100 * oracle.depth_position_m, "cm")


def speed(extractor: Extractor, stage: StubStage, name: str) -> None:
    best, best_cpu = float("inf"), float("inf")
    parts: dict[str, float] = {}
    for _ in range(SPEED_RUNS):
        # Extractor.extract's own steps, timed around the MediaPipe share it records. CPU time (of every thread of
        # the process, all on the one core) beside wall time: on a machine busy with other work, the wall time
        # counts the waits for the core as well.
        started, started_cpu = time.perf_counter(), time.process_time()
        frames = decode_frames(stage.video)
        decoded = time.perf_counter()
        obs = extractor.observe(frames, stage.truth.fps, "right")
        observed = time.perf_counter()
        doc = extractor.reconstruct(obs, stage.truth.intrinsics, "request")
        finished, cpu = time.perf_counter(), time.process_time() - started_cpu
        best_cpu = min(best_cpu, cpu)
        if finished - started < best:
            best = finished - started
            mediapipe = obs.track.landmarker_s
            parts = {
                "of which decoding per frame": decoded - started,
                "of which MediaPipe per frame": mediapipe,
                "of which background tracking and hand following per frame": observed - decoded - mediapipe,
                "of which reconstruction (fit to retargeting) per frame": finished - observed,
            }
    print(
        f"extractor speed, one core, one {doc.frame_count}-frame {doc.width}x{doc.height} {name} stage (best of "
        f"{SPEED_RUNS}; load average {os.getloadavg()[0]:.1f}):"
    )
    row("whole extraction", doc.frame_count / best, "frames/s", ">= 30")
    row("whole extraction per frame", 1000 * best / doc.frame_count, "ms")
    for part, seconds in parts.items():
        row(part, 1000 * seconds / doc.frame_count, "ms")
    row("whole extraction, CPU time", doc.frame_count / best_cpu, "frames/s", ">= 30")


def cpu() -> str:
    """The CPU's name with its family and model numbers: MediaPipe's landmarks, and with them every figure, follow the
    CPU's instruction set, and a name alone ("AMD EPYC") does not tell one generation from another (family 23 is
    the first and second Zen generations, models 1 and 49)."""
    fields: dict[str, str] = {}
    if Path("/proc/cpuinfo").is_file():
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if not line.strip():
                break
            fields.setdefault(key.strip(), value.strip())
    if "model name" not in fields:
        return platform.processor() or platform.machine()
    return f"{fields['model name']}, family {fields.get('cpu family', '?')} model {fields.get('model', '?')}"


def videos(make: Callable[[int, bool], list[StubStage]], seeds: int) -> list[StubStage]:
    return [stage for seed in range(seeds) for stage in make(seed, seed % 5 == 1)]


def main(seeds: int, size_seeds: int) -> None:
    cv2.setNumThreads(1)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    extractor = Extractor(get_settings().hand_model)
    print(f"cpu: {cpu()}")
    print(f"extractor accuracy: {seeds} videos per hand (50th percentile), {size_seeds} per other size")
    report(
        "stub hand (developed on)", measure(extractor, videos(lambda s, r: make_stages(s, r), seeds)), "<= 1.5", True
    )
    report(
        "mesh hand, 50th percentile (never tuned on)",
        measure(extractor, videos(lambda s, r: make_mesh_stages(s, "p50", r), seeds)),
        "<= 1.5",
        True,
    )
    for size in ("p5", "p95"):
        report(
            f"mesh hand, {size[1:]}th percentile",
            measure(extractor, videos(lambda s, r, size=size: make_mesh_stages(s, size, r), size_seeds)),
            "<= 2",
            False,
        )
    speed(extractor, make_stages(0, with_release=False)[0], "stub")
    speed(extractor, make_mesh_stages(0, "p50")[0], "mesh hand")
    extractor.close()


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20, int(sys.argv[2]) if len(sys.argv) > 2 else 6)
