"""Stub planner stages with their exact 3D truth, made directly through the backend (no queue), for the extractor's
tests and benchmark.

Each seed gives stage 1 (reach, grasp, lift: one of four approach directions) and, for `with_release` seeds, stage 2
continuing it (place, release, retreat), over the bundled tabletop image, through H.264 like a real plan.
"""

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from services.planner.backends.base import FPS, StageInput
from services.planner.backends.stub.backend import StubBackend
from shared.schemas.common import Intrinsics
from shared.schemas.stage import HandTruth
from shared.video import encode_mp4

TABLETOP = Path(__file__).resolve().parents[2] / "examples" / "tabletop.png"
TRUE_INTRINSICS = Intrinsics(fx=640.0, fy=640.0, cx=421.0, cy=236.0)
"""The camera the stages are rendered with: a wider lens (66 degrees) than the extractor's default (60), and a
principal point off the image centre, so that the default-intrinsics measurements measure something."""


@dataclass(frozen=True)
class StubStage:
    seed: int
    stage: int
    video: bytes
    """H.264 MP4, 49 frames of 832x480 at 16 fps."""
    truth: HandTruth
    depth_png: bytes
    """The first frame's hand depth, 16-bit PNG in millimetres (0 where there is no hand)."""


@lru_cache(maxsize=1)
def tabletop() -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(TABLETOP)), cv2.COLOR_BGR2RGB)


def make_stages(seed: int, with_release: bool, intrinsics: Intrinsics = TRUE_INTRINSICS) -> list[StubStage]:
    """Stage 1 of `seed` and, with `with_release`, stage 2 continuing it from its last frame."""
    backend = StubBackend()
    stages = []
    history, state = None, {}
    for stage in (1, 2) if with_release else (1,):
        out = backend.generate(
            StageInput(
                stage=stage,
                num_stages=2,
                instruction="pick up the object and put it down",
                image=tabletop(),
                history=history,
                seed=seed,
                steps=1,
                text_guidance=0.0,
                history_guidance=0.0,
                intrinsics=intrinsics,
                previous_state=state,
            ),
            lambda fraction: None,
        )
        truth = HandTruth.model_validate_json(out.artifacts["truth.json"])
        stages.append(StubStage(seed, stage, encode_mp4(out.frames, FPS), truth, out.artifacts["depth.png"]))
        history, state = out.frames[-1:], out.state
    return stages
