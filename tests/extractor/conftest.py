"""One extractor and a small set of videos of both test hands, tracked once by MediaPipe, for the whole extractor
suite."""

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest

from services.extractor.pipeline import Extractor, Observation
from shared.errors import StageFailed
from shared.settings import get_settings
from shared.video import decode_frames
from tests.extractor.stub_stages import StubStage, make_stages
from tests.mesh_hand.stages import make_mesh_stages

STUB_SEEDS = range(6)
MESH_SEEDS = range(3)
RELEASE_SEEDS = frozenset({1})
"""Seeds whose stage 2 (place, release, retreat) is extracted too: every seed gives a reach-grasp-lift stage from
one of four approach directions, these also the release motion and its open event."""
SIZE_SEEDS = range(2)
"""Seeds of the mesh hand's 5th and 95th percentile sizes."""


@dataclass(frozen=True)
class TrackedStage:
    hand: str
    """"stub", or the mesh hand's size: "p50", "p5", "p95"."""
    stage: StubStage
    frames: np.ndarray
    observation: Observation | None
    """None where MediaPipe found no hand in the whole video (the extraction fails there)."""


@pytest.fixture(scope="session")
def extractor() -> Iterator[Extractor]:
    extractor = Extractor(get_settings().hand_model)
    yield extractor
    extractor.close()


@pytest.fixture(scope="session")
def tracked_stages(extractor: Extractor) -> list[TrackedStage]:
    """Every stage of the subset, decoded from its H.264 video and observed (MediaPipe, background) once: the stub
    hand (STUB_SEEDS) and the mesh hand (MESH_SEEDS at the 50th percentile, SIZE_SEEDS at the 5th and 95th)."""
    videos = [("stub", stage) for seed in STUB_SEEDS for stage in make_stages(seed, seed in RELEASE_SEEDS)]
    videos += [("p50", stage) for seed in MESH_SEEDS for stage in make_mesh_stages(seed, "p50", seed in RELEASE_SEEDS)]
    videos += [(size, stage) for size in ("p5", "p95") for seed in SIZE_SEEDS for stage in make_mesh_stages(seed, size)]
    out = []
    for hand, stage in videos:
        frames = decode_frames(stage.video)
        try:
            observation: Observation | None = extractor.observe(frames, stage.truth.fps, "right")
        except StageFailed:
            observation = None
        out.append(TrackedStage(hand, stage, frames, observation))
    return out
