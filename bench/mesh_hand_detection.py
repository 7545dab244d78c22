"""MediaPipe on the second test hand (tests/mesh_hand): detection rate, handedness score and 2D keypoint error per
video, and the render time per frame.

Over SEEDS seeds (stage 1 of each, stage 2 too for every fifth seed) of one hand size, renders each video afresh
(no cache, so the render time is measured), tracks the right hand with the extractor's HandKeypointDetector and
prints per video: approach and camera motion, detected share of the frames (every keypoint of every frame is in
view by construction), MediaPipe's mean handedness score for "right", and the median distance between MediaPipe's
21 keypoints and the true keypoints' projections.

    OMP_NUM_THREADS=1 taskset -c 0 python bench/mesh_hand_detection.py [SEEDS] [p5|p50|p95]
"""

import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np

from services.extractor.keypoints import HandKeypointDetector
from shared.geometry import project
from shared.settings import get_settings
from shared.video import decode_frames
from tests.mesh_hand.motion import APPROACHES
from tests.mesh_hand.stages import CAMERA_MOTIONS, render_mesh_stages


def main(seeds: int, size: str) -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    detector = HandKeypointDetector(get_settings().hand_model)
    detected, render_s, frames_rendered = [], 0.0, 0
    print(f"mesh hand, {size}, {seeds} seeds:")
    print(
        f"  {'seed':>4} {'stage':>5} {'approach':<11} {'camera':<6} {'detected %':>10} {'right score':>11} "
        f"{'2D error px':>11}"
    )
    for seed in range(seeds):
        started = time.perf_counter()
        stages = render_mesh_stages(seed, size, with_release=seed % 5 == 1)  # type: ignore[arg-type]
        render_s += time.perf_counter() - started
        for stage in stages:
            frames = decode_frames(stage.video)
            frames_rendered += len(frames)
            track = detector.track(frames, stage.truth.fps, "right")
            k = stage.truth.intrinsics
            truth_uv = np.stack(
                [project(np.array(f.keypoints_cam), k.fx, k.fy, k.cx, k.cy) for f in stage.truth.frames]
            )
            error = np.linalg.norm(track.uv - truth_uv, axis=2)[track.detected]
            detected.append(track.detected)
            score = track.confidence[track.detected].mean() if track.detected.any() else float("nan")
            print(
                f"  {seed:>4} {stage.stage:>5} {APPROACHES[seed % len(APPROACHES)]:<11} "
                f"{CAMERA_MOTIONS[seed % len(CAMERA_MOTIONS)]:<6} {100 * track.detected.mean():>10.1f} "
                f"{score:>11.2f} {np.median(error) if error.size else float('nan'):>11.1f}"
            )
    rates = np.array([d.mean() for d in detected])
    print(
        f"  detected, all frames: {100 * np.concatenate(detected).mean():.1f} %; videos at >= 95 %: "
        f"{(rates >= 0.95).sum()} of {len(rates)}"
    )
    print(f"  render time per frame (one core): {1000 * render_s / frames_rendered:.0f} ms")
    detector.close()


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20, sys.argv[2] if len(sys.argv) > 2 else "p50")
