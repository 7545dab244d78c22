"""The interface every planner backend implements: one stage in, one stage of video out."""

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from shared.schemas.common import Intrinsics
from shared.settings import Settings

FRAMES_PER_STAGE = 49
FPS = 16.0
WIDTH, HEIGHT = 832, 480

ProgressCallback = Callable[[float], None]
"""Called with the stage's progress in 0..1; raises shared.errors.JobCanceled when the plan was canceled."""


@dataclass(frozen=True)
class StageInput:
    stage: int
    """1-based stage index."""
    num_stages: int
    instruction: str
    image: np.ndarray
    """The plan's conditioning image, (480, 832, 3) uint8 RGB."""
    history: np.ndarray | None
    """The previous stage's last `history_frames` frames, (h, 480, 832, 3) RGB, float32 in [0, 1] (the lossless
    hand-off, `stages/<k>/history.safetensors`) or uint8; None for stage 1."""
    seed: int
    """Seed of this stage (and candidate): `shared.seeds.stage_seed` of the plan's seed."""
    steps: int
    text_guidance: float
    history_guidance: float
    intrinsics: Intrinsics
    """Intrinsics of the 832x480 planner frame, pixels."""
    previous_state: dict[str, Any] = field(default_factory=dict)
    """The previous stage's `StageOutput.state` ({} for stage 1)."""
    keep_frames: int = 1
    """How many of the last frames `StageOutput.tail` keeps: the next stage's history length."""


@dataclass
class StageOutput:
    frames: np.ndarray
    """(49, 480, 832, 3) uint8 RGB. For a stage > 1 the first h frames are the history it continued from."""
    state: dict[str, Any] = field(default_factory=dict)
    """JSON-able state the next stage continues from (stored in stage.json as backend_state)."""
    artifacts: dict[str, bytes] = field(default_factory=dict)
    """Extra files, named relative to stages/<k>/ (the stub writes truth.json and depth.png)."""
    tail: np.ndarray | None = None
    """The last `keep_frames` frames before rounding to 8 bits, (keep, 480, 832, 3) float32 in [0, 1]: what the
    next stage continues from, as the reference hands on its float video."""


def unit_frames(frames: np.ndarray) -> np.ndarray:
    """RGB frames as float32 in [0, 1]: uint8 scaled by 1/255, float32 passed through unchanged."""
    if frames.dtype == np.uint8:
        return frames.astype(np.float32) / 255.0
    return frames.astype(np.float32, copy=False)


class PlannerBackend(ABC):
    """Loaded once per worker; `generate` runs once per stage job."""

    name: str

    @classmethod
    def from_settings(cls, settings: Settings) -> "PlannerBackend":
        """Build the backend, loading its model once; the default takes no settings."""
        return cls()

    @abstractmethod
    def generate(self, inp: StageInput, on_progress: ProgressCallback) -> StageOutput: ...

    def generate_candidates(
        self, inp: StageInput, seeds: list[int], on_progress: ProgressCallback
    ) -> list[StageOutput]:
        """One stage output per seed (the stage's candidates, best-of-N), in seed order. This default generates
        them one after another; a backend that can batch them overrides it."""
        outputs = []
        for index, seed in enumerate(seeds):

            def progress(fraction: float, index: int = index) -> None:
                on_progress((index + fraction) / len(seeds))

            outputs.append(self.generate(replace(inp, seed=seed), progress))
        return outputs
