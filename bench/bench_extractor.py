"""Extractor accuracy against the stub planner's ground truth, and its speed on one core.

Over SEEDS seeds (stage 1 of each: reach, grasp, lift from one of four directions; stage 2 too for every fifth
seed: place, release, retreat), each stage observed once by MediaPipe and reconstructed three ways, prints the
figures of issue 3 next to their bounds:

- detection rate; with the true intrinsics: median wrist position, displacement and rotation errors; with the
  first frame's depth: median position error; with the default intrinsics: median position error (no bound) and
  wrist path direction error; grasp event offsets; robot fingertip direction error;
- whole extraction of one 49-frame 832x480 stage (decode, keypoints, lifting, camera motion, smoothing, both
  retargetings) in frames/s, next to MediaPipe's own per-frame time from the same run;
- two diagnostics of the depth, which the unmet bounds come from: how large MediaPipe's 2D palm looks against the
  true palm's projection with the hand open and closed (depth is inversely proportional to it), and the
  displacement error the wrist's 2D keypoint would give if each frame's depth were exact.

    OMP_NUM_THREADS=1 taskset -c 0 python bench/bench_extractor.py [SEEDS]
"""

import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from services.extractor.evaluation import fingertip_direction_errors, trajectory_errors  # noqa: E402
from services.extractor.keypoints import HandTrack  # noqa: E402
from services.extractor.lifting import PALM, decode_depth_png  # noqa: E402
from services.extractor.pipeline import MIN_CONFIDENCE, Extractor  # noqa: E402
from shared.geometry import default_intrinsics  # noqa: E402
from shared.schemas.common import Intrinsics  # noqa: E402
from shared.schemas.stage import HandTruth  # noqa: E402
from shared.video import decode_frames  # noqa: E402
from tests.extractor.stub_stages import make_stages  # noqa: E402

SPEED_RUNS = 3


def row(name: str, value: float, unit: str, bound: str = "") -> None:
    print(f"  {name:<52} {value:9.3f} {unit:<8} {bound}")


def palm_scales(track: HandTrack, truth: HandTruth) -> tuple[np.ndarray, np.ndarray]:
    """Per confidently tracked frame, the size of MediaPipe's 2D palm over the true palm's projection (RMS
    spread about the centroid), and the true finger closure (0 open .. 1 closed)."""
    k = truth.intrinsics
    points = np.array([f.keypoints_cam for f in truth.frames])[:, PALM]
    projected = points[..., :2] / points[..., 2:] * [k.fx, k.fy] + [k.cx, k.cy]
    seen = track.detected & (track.confidence >= MIN_CONFIDENCE)

    def spread(uv: np.ndarray) -> np.ndarray:
        return np.sqrt(((uv - uv.mean(axis=1, keepdims=True)) ** 2).sum(axis=(1, 2)))

    closure = np.array([f.closure if f.closure is not None else np.nan for f in truth.frames])
    return spread(track.uv[seen][:, PALM]) / spread(projected[seen]), closure[seen]


def exact_depth_displacement(track: HandTrack, truth: HandTruth) -> np.ndarray:
    """Wrist displacement errors (meters) from the first confidently tracked frame when the wrist is put on its
    2D keypoint's ray at the true depth: what the lifting could reach with a perfect depth cue."""
    k = truth.intrinsics
    seen = np.flatnonzero(track.detected & (track.confidence >= MIN_CONFIDENCE))
    wrist = np.array([f.wrist_position for f in truth.frames])[seen]
    rays = np.column_stack([(track.uv[seen, 0, 0] - k.cx) / k.fx, (track.uv[seen, 0, 1] - k.cy) / k.fy,
                            np.ones(len(seen))])
    estimate = rays * wrist[:, 2:]
    return np.linalg.norm((estimate[1:] - estimate[0]) - (wrist[1:] - wrist[0]), axis=1)


def main(seeds: int) -> None:
    cv2.setNumThreads(1)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    extractor = Extractor()
    errors: dict[str, list] = {"true": [], "depth": [], "default": []}
    fingertips, detected, motions = [], [], set()
    scales, closures, exact_depth = [], [], []
    for seed in range(seeds):
        for stage in make_stages(seed, with_release=seed % 5 == 1):
            frames = decode_frames(stage.video)
            obs = extractor.observe(frames, stage.truth.fps, "right")
            detected.append(obs.track.detected)
            scale, closure = palm_scales(obs.track, stage.truth)
            scales.append(scale)
            closures.append(closure)
            exact_depth.append(exact_depth_displacement(obs.track, stage.truth))
            motions.add(stage.truth.motion)
            default = Intrinsics(**default_intrinsics(obs.width, obs.height))
            depth = decode_depth_png(stage.depth_png, (obs.height, obs.width))
            for name, k, source, d in (("true", stage.truth.intrinsics, "request", None),
                                       ("depth", stage.truth.intrinsics, "request", depth),
                                       ("default", default, "default", None)):
                doc = extractor.reconstruct(obs, k, source, d)
                errors[name].append(trajectory_errors(doc, stage.truth))
                if name == "true":
                    fingertips.append(fingertip_direction_errors(doc, stage.truth, extractor.retargeter))

    def median(condition: str, field: str) -> float:
        return float(np.median(np.concatenate([getattr(e, field) for e in errors[condition]])))

    offsets = [o for e in errors["true"] for o in e.event_frames]
    found = [o for o in offsets if o is not None]
    print(f"extractor accuracy: {seeds} seeds, {len(errors['true'])} stages, motions {sorted(motions)}")
    row("hand detected", 100 * float(np.concatenate(detected).mean()), "%", ">= 95")
    row("true intrinsics: median wrist position error", 100 * median("true", "position_m"), "cm", "<= 3")
    row("true intrinsics: median displacement error", 100 * median("true", "displacement_m"), "cm", "<= 1")
    row("true intrinsics: median wrist rotation error", median("true", "rotation_deg"), "deg", "<= 15")
    row("first-frame depth: median wrist position error", 100 * median("depth", "position_m"), "cm", "<= 1.5")
    row("default intrinsics: median wrist position error", 100 * median("default", "position_m"), "cm", "(reported)")
    row("default intrinsics: median path direction error", median("default", "path_direction_deg"), "deg", "<= 10")
    row("grasp events found", len(found), f"of {len(offsets)}", "all")
    row("grasp events: largest offset", max((abs(o) for o in found), default=float("nan")), "frames", "<= 2")
    row("grasp events: extra", sum(e.extra_events for e in errors["true"]), "", "0")
    row("robot fingertip direction error (median)", float(np.median(np.concatenate(fingertips))), "deg", "<= 15")
    scale, closure = np.concatenate(scales), np.concatenate(closures)
    print("depth diagnostics:")
    row("true intrinsics: median path direction error", median("true", "path_direction_deg"), "deg", "(reported)")
    row("MediaPipe 2D palm size / true, hand open (median)", float(np.median(scale[closure < 0.05])), "")
    row("MediaPipe 2D palm size / true, hand closed (median)", float(np.median(scale[closure > 0.95])), "")
    row("displacement error with exact depth (median)", 100 * float(np.median(np.concatenate(exact_depth))), "cm")

    stage = make_stages(0, with_release=False)[0]
    best, mediapipe_ms = float("inf"), float("inf")
    for _ in range(SPEED_RUNS):
        # Extractor.extract's own steps, timed around the MediaPipe share it records.
        started = time.perf_counter()
        frames = decode_frames(stage.video)
        obs = extractor.observe(frames, stage.truth.fps, "right")
        doc = extractor.reconstruct(obs, stage.truth.intrinsics, "request")
        elapsed = time.perf_counter() - started
        if elapsed < best:
            best, mediapipe_ms = elapsed, 1000 * obs.track.landmarker_s / doc.frame_count
    print(f"extractor speed, one core, one {doc.frame_count}-frame {doc.width}x{doc.height} stage (best of "
          f"{SPEED_RUNS}):")
    row("whole extraction", doc.frame_count / best, "frames/s", ">= 30")
    row("whole extraction per frame", 1000 * best / doc.frame_count, "ms")
    row("of which MediaPipe per frame", mediapipe_ms, "ms")
    extractor.close()


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20)
