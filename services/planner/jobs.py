"""The planner's job: generate one stage of a plan's video, as one or several candidates (best-of-N `samples`).

With one sample the stage is published at once (`stages/<k>/...` and the plan's `video.mp4`). With more, each
candidate goes to `stages/<k>/candidates/<i>/` and the stage's select job (shared.selection) publishes the best.
Stage k > 1 continues from stage k - 1's lossless `history.safetensors` and its `stage.json` backend state.
"""

import time
from functools import partial
from typing import Any

import cv2
import numpy as np

from services.planner.backends import load_backend
from services.planner.backends.base import (
    FPS,
    FRAMES_PER_STAGE,
    HEIGHT,
    WIDTH,
    PlannerBackend,
    StageInput,
    StageOutput,
)
from services.planner.history import history_bytes, load_history
from services.planner.seeds import stage_seed
from shared.context import WorkerContext
from shared.errors import StageFailed
from shared.geometry import default_intrinsics
from shared.jobs import JobContext, run_job
from shared.schemas.common import Intrinsics
from shared.schemas.stage import StageInfo
from shared.settings import Settings
from shared.stages import HISTORY, STAGE_JSON, VIDEO, candidate_folder, stage_folder, write_plan_video
from shared.video import encode_mp4


def setup(settings: Settings) -> PlannerBackend:
    """The worker's core: the configured backend, loaded once per worker process."""
    return load_backend(settings)


def run_stage(worker: WorkerContext[PlannerBackend], plan_id: str, job_name: str) -> dict[str, Any]:
    """RQ job: planner stage `job_name` (planner-<k>) of plan `plan_id`."""
    backend = worker.core
    return run_job(worker, plan_id, job_name, partial(_generate_stage, backend=backend), backend=backend.name)


def _generate_stage(ctx: JobContext, backend: PlannerBackend) -> None:
    spec, store, k = ctx.spec, ctx.store, ctx.job.stage
    assert k is not None
    options = spec.options
    decoded = cv2.imdecode(np.frombuffer(store.get(spec.id, "input.png"), np.uint8), cv2.IMREAD_COLOR)
    if decoded is None:
        raise StageFailed(f"plan {spec.id}'s input.png cannot be decoded")
    image = cv2.cvtColor(decoded, cv2.COLOR_BGR2RGB)
    history, previous_state = None, {}
    if k > 1:
        history = load_history(store.get(spec.id, f"{stage_folder(k - 1)}/{HISTORY}"))
        previous = StageInfo.model_validate_json(store.get(spec.id, f"{stage_folder(k - 1)}/{STAGE_JSON}"))
        previous_state = previous.backend_state
    seeds = [stage_seed(options.seed or 0, k, i) for i in range(1, options.samples + 1)]
    started = time.monotonic()
    outputs = backend.generate_candidates(
        StageInput(
            stage=k,
            num_stages=len(spec.instructions),
            instruction=spec.instructions[k - 1],
            image=image,
            history=history,
            seed=seeds[0],
            steps=options.steps,
            text_guidance=options.text_guidance,
            history_guidance=options.history_guidance,
            previous_state=previous_state,
            intrinsics=spec.intrinsics or Intrinsics(**default_intrinsics(WIDTH, HEIGHT)),
            keep_frames=options.history_frames,
        ),
        seeds,
        lambda fraction: ctx.progress(0.9 * fraction),
    )
    duration = round(time.monotonic() - started, 3)
    best_of_n = options.samples > 1
    for index, (seed, out) in enumerate(zip(seeds, outputs), start=1):
        folder = candidate_folder(k, index) if best_of_n else stage_folder(k)
        _write_output(ctx, backend.name, folder, out, seed, duration, index if best_of_n else None)
    ctx.progress(0.95)
    if not best_of_n:
        write_plan_video(store, spec.id, options.history_frames, k, FPS, ctx.put)


def _write_output(
    ctx: JobContext, backend: str, folder: str, out: StageOutput, seed: int, duration_s: float, candidate: int | None
) -> None:
    """One stage output's video, lossless history, backend artifacts and stage.json under `folder`."""
    spec, k, options = ctx.spec, ctx.job.stage, ctx.spec.options
    assert k is not None
    if out.frames.shape != (FRAMES_PER_STAGE, HEIGHT, WIDTH, 3):
        raise StageFailed(f"backend {backend} returned frames of shape {out.frames.shape}")
    if out.tail is None or len(out.tail) != options.history_frames:
        raise StageFailed(f"backend {backend} kept no history of {options.history_frames} frames")
    for name, data in out.artifacts.items():
        ctx.put(f"{folder}/{name}", data)
    ctx.put(f"{folder}/{VIDEO}", encode_mp4(out.frames, FPS))
    ctx.put(f"{folder}/{HISTORY}", history_bytes(out.tail))
    h = options.history_frames if k > 1 else 0
    info = StageInfo(
        plan_id=spec.id,
        stage=k,
        instruction=spec.instructions[k - 1],
        backend=backend,
        seed=seed,
        steps=options.steps,
        text_guidance=options.text_guidance,
        history_guidance=options.history_guidance,
        history_frames=h,
        frames=len(out.frames),
        fps=FPS,
        width=WIDTH,
        height=HEIGHT,
        first_frame=0 if k == 1 else FRAMES_PER_STAGE + (k - 2) * (FRAMES_PER_STAGE - h),
        duration_s=duration_s,
        backend_state=out.state,
        candidate=candidate,
    )
    ctx.put(f"{folder}/{STAGE_JSON}", info.model_dump_json(by_alias=True, indent=2).encode())
