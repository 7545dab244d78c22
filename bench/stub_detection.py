"""How well MediaPipe Hands sees the stub planner's hand, and how fast the stub renders.

Over SEEDS seeds x 2 stages (the second continuing the first from its last frame) on the bundled tabletop image,
prints: detection rate (VIDEO mode, as the extractor runs it, and IMAGE mode, palm detection on every frame), the
median 2D keypoint error (px) against the projected truth, MediaPipe's handedness labels, render ms per frame and
MediaPipe ms per frame.

    python bench/stub_detection.py [SEEDS [video|image ...]]
"""

import sys
import time
from collections import Counter
from pathlib import Path

import cv2
import mediapipe as mp
import numpy as np
from mediapipe.tasks.python import vision
from mediapipe.tasks.python.core.base_options import BaseOptions

from services.planner.backends.base import FPS, HEIGHT, WIDTH, StageInput
from services.planner.backends.stub.backend import StubBackend
from shared.geometry import default_intrinsics, project
from shared.schemas.common import Intrinsics
from shared.schemas.stage import HandTruth
from shared.settings import get_settings

IMAGE = Path(__file__).resolve().parents[1] / "examples" / "tabletop.png"
HISTORY = 1


def landmarker(video: bool) -> vision.HandLandmarker:
    mode = vision.RunningMode.VIDEO if video else vision.RunningMode.IMAGE
    options = vision.HandLandmarkerOptions(
        base_options=BaseOptions(model_asset_path=str(get_settings().hand_model)), running_mode=mode, num_hands=1
    )
    return vision.HandLandmarker.create_from_options(options)


def detect(frames: np.ndarray, video: bool) -> tuple[list[np.ndarray | None], list[str], float]:
    """Per frame the 21 keypoints (px) or None, the handedness labels seen, and seconds inside MediaPipe."""
    found: list[np.ndarray | None] = []
    labels: list[str] = []
    spent = 0.0
    detector = landmarker(video)
    try:
        for i, frame in enumerate(frames):
            image = mp.Image(image_format=mp.ImageFormat.SRGB, data=np.ascontiguousarray(frame))
            started = time.perf_counter()
            result = detector.detect_for_video(image, int(i * 1000 / FPS)) if video else detector.detect(image)
            spent += time.perf_counter() - started
            if not result.hand_landmarks:
                found.append(None)
                continue
            found.append(np.array([[p.x * frame.shape[1], p.y * frame.shape[0]] for p in result.hand_landmarks[0]]))
            labels.append(result.handedness[0][0].category_name)
    finally:
        detector.close()
    return found, labels, spent


def main() -> None:
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    modes = sys.argv[2:] or ["video", "image"]
    image = cv2.cvtColor(cv2.imread(str(IMAGE)), cv2.COLOR_BGR2RGB)
    k = Intrinsics(**default_intrinsics(WIDTH, HEIGHT))
    backend = StubBackend()
    render_s, frames_drawn = 0.0, 0
    stats = {mode: {"found": 0, "frames": 0, "errors": [], "labels": Counter(), "seconds": 0.0} for mode in modes}
    motions: Counter = Counter()
    for seed in range(seeds):
        history, state = None, {}
        for stage in (1, 2):
            inp = StageInput(
                stage=stage,
                num_stages=2,
                instruction="pick up the object",
                image=image,
                history=history,
                seed=seed,
                steps=1,
                text_guidance=0.0,
                history_guidance=0.0,
                intrinsics=k,
                previous_state=state,
            )
            started = time.process_time()
            out = backend.generate(inp, lambda fraction: None)
            render_s += time.process_time() - started
            h = 0 if history is None else len(history)
            frames_drawn += len(out.frames) - h
            truth = HandTruth.model_validate_json(out.artifacts["truth.json"])
            motions[truth.motion] += 1
            for mode, s in stats.items():
                found, labels, spent = detect(out.frames, video=mode == "video")
                s["seconds"] += spent
                s["labels"].update(labels)
                for f, kp in zip(truth.frames[h:], found[h:]):
                    s["frames"] += 1
                    if kp is not None:
                        s["found"] += 1
                        s["errors"].append(
                            np.linalg.norm(kp - project(np.array(f.keypoints_cam), k.fx, k.fy, k.cx, k.cy), axis=1)
                        )
            history, state = out.frames[-HISTORY:], out.state
    print(f"stub backend, {seeds} seeds x 2 stages, history {HISTORY} frame(s), {IMAGE.name} background")
    print(f"motions: {dict(motions)}")
    print(f"render: {1000 * render_s / frames_drawn:.1f} ms per frame (CPU time, one thread, truth and state included)")
    for mode, s in stats.items():
        errors = np.concatenate(s["errors"]) if s["errors"] else np.array([np.nan])
        per_point = np.median(np.stack(s["errors"]), axis=0) if s["errors"] else []
        print(
            f"MediaPipe {mode:5s}: detected {s['found']}/{s['frames']} = {s['found'] / s['frames']:.1%} of new "
            f"frames, median keypoint error {np.median(errors):.1f} px (90th pct {np.percentile(errors, 90):.1f}), "
            f"{1000 * s['seconds'] / s['frames']:.1f} ms per frame, handedness {dict(s['labels'])}"
        )
        print(f"  median error per keypoint (px): {np.round(per_point, 1).tolist()}")


if __name__ == "__main__":
    main()
