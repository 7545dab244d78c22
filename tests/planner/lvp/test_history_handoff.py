"""Stage hand-off through the queue: a 2-stage tiny-`lvp` plan whose planner jobs run in this process (an RQ
worker in burst mode over the test Redis), so the test sees what each stage gave and received.

Stage 2's history input must be bit-equal to stage 1's float output frames (not its 8-bit H.264 video), both as
the job read it from `stages/1/history.safetensors` and as the backend returned it; every stage has its own seed."""

import io
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from redis import Redis

from services.planner.backends.base import HEIGHT, WIDTH, PlannerBackend, ProgressCallback, StageInput, StageOutput
from services.planner.backends.lvp.backend import LvpBackend
from services.planner.history import load_history
from services.planner.seeds import stage_seed
from shared.ids import new_id
from shared.queue import enqueue_chain, plan_chain, queue
from shared.records import PlanRecords, now
from shared.schemas.plan import PlanOptions, PlanSpec
from shared.schemas.stage import StageInfo
from shared.settings import Settings
from shared.store import open_store
from shared.video import decode_frames
from shared.worker import HeartbeatWorker, worker_context
from tests.planner.lvp.test_lvp_queue_e2e import TRANSFORMER_832X480, VAE_832X480
from tests.planner.lvp.tiny import build_models, save_original_layout, write_configs

HISTORY = 5


class Recorder(PlannerBackend):
    """The real tiny backend, keeping every stage's input and outputs for the test to compare."""

    name = "lvp"

    def __init__(self, inner: LvpBackend) -> None:
        self.inner = inner
        self.calls: list[tuple[StageInput, list[StageOutput]]] = []

    def generate(self, inp: StageInput, on_progress: ProgressCallback) -> StageOutput:
        return self.generate_candidates(inp, [inp.seed], on_progress)[0]

    def generate_candidates(
        self, inp: StageInput, seeds: list[int], on_progress: ProgressCallback
    ) -> list[StageOutput]:
        outputs = self.inner.generate_candidates(inp, seeds, on_progress)
        self.calls.append((inp, outputs))
        return outputs


@pytest.fixture
def recorder(tmp_path: Path) -> Recorder:
    model_dir = save_original_layout(build_models(0, TRANSFORMER_832X480, VAE_832X480), tmp_path / "model")
    config_dir = write_configs(tmp_path / "config", TRANSFORMER_832X480, VAE_832X480)
    return Recorder(LvpBackend.load(model_dir, config_dir=config_dir, device="cpu", dtype="float32"))


def test_stage_two_continues_from_stage_ones_float_frames(redis: Redis, settings: Settings, recorder: Recorder) -> None:
    options = PlanOptions(robot="none", seed=3, steps=1, history_frames=HISTORY)
    spec = PlanSpec(
        id=new_id("pl"),
        owner="o",
        created_at=now(),
        instructions=["a hand picks up the cup", "moves it left"],
        options=options,
        jobs=plan_chain(2, "none")[:2],
    )
    store = open_store(settings, redis)
    image = np.random.default_rng(0).integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8)
    png = io.BytesIO()
    Image.fromarray(image).save(png, format="PNG")
    store.put(spec.id, "input.png", png.getvalue())
    PlanRecords(redis).create(spec, artifacts=["input.png"])
    enqueue_chain(redis, spec, settings)
    planner = queue("planner", redis)
    HeartbeatWorker([planner], worker_context(settings, lambda _: recorder)).work(burst=True)

    assert [call[0].stage for call in recorder.calls] == [1, 2]
    (first_in, (first_out,)), (second_in, _) = recorder.calls
    stored = load_history(store.get(spec.id, "stages/1/history.safetensors"))
    assert first_out.tail is not None and second_in.history is not None
    assert second_in.history.dtype == stored.dtype == np.float32 and second_in.history.shape == (HISTORY, 480, 832, 3)
    assert np.array_equal(second_in.history, first_out.tail) and np.array_equal(stored, first_out.tail)
    mp4 = decode_frames(store.get(spec.id, "stages/1/video.mp4"), last=HISTORY).astype(np.float32) / 255
    assert not np.array_equal(second_in.history, mp4)
    assert np.abs(second_in.history - mp4).max() > 1 / 255  # the H.264 round trip it no longer takes

    seeds = [StageInfo.model_validate_json(store.get(spec.id, f"stages/{k}/stage.json")).seed for k in (1, 2)]
    assert seeds == [first_in.seed, second_in.seed] == [stage_seed(3, 1), stage_seed(3, 2)] == [3, 1003]
