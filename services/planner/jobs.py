"""The planner's job: generate one stage of a plan's video and append it to the plan's video."""

import time

import cv2
import numpy as np

from services.planner.backends import load_backend
from services.planner.backends.base import FPS, FRAMES_PER_STAGE, HEIGHT, WIDTH, PlannerBackend, StageInput
from shared.errors import StageFailed
from shared.geometry import default_intrinsics
from shared.jobs import JobContext, run_job
from shared.schemas.common import Intrinsics
from shared.schemas.stage import StageInfo
from shared.settings import get_settings
from shared.video import decode_frames, encode_mp4

_backend: PlannerBackend | None = None


def setup() -> None:
    """Load the configured backend once per worker process."""
    global _backend
    _backend = load_backend(get_settings())


def backend() -> PlannerBackend:
    if _backend is None:
        setup()
    assert _backend is not None
    return _backend


def run_stage(plan_id: str, job_name: str) -> dict:
    """RQ job: planner stage `job_name` (planner-<k>) of plan `plan_id`."""
    return run_job(plan_id, job_name, _generate_stage, backend=backend().name)


def _generate_stage(ctx: JobContext) -> None:
    spec, store, k = ctx.spec, ctx.store, ctx.job.stage
    assert k is not None
    options = spec.options
    image = cv2.cvtColor(cv2.imdecode(np.frombuffer(store.get(spec.id, "input.png"), np.uint8), cv2.IMREAD_COLOR),
                         cv2.COLOR_BGR2RGB)
    history, previous_state = None, {}
    if k > 1:
        history = decode_frames(store.get(spec.id, f"stages/{k - 1}/video.mp4"), last=options.history_frames)
        previous = StageInfo.model_validate_json(store.get(spec.id, f"stages/{k - 1}/stage.json"))
        previous_state = previous.backend_state
    started = time.monotonic()
    out = backend().generate(
        StageInput(
            stage=k, num_stages=len(spec.instructions), instruction=spec.instructions[k - 1], image=image,
            history=history, seed=options.seed or 0, steps=options.steps, text_guidance=options.text_guidance,
            history_guidance=options.history_guidance, previous_state=previous_state,
            intrinsics=spec.intrinsics or Intrinsics(**default_intrinsics(WIDTH, HEIGHT)),
        ),
        lambda fraction: ctx.progress(0.9 * fraction),
    )
    if out.frames.shape != (FRAMES_PER_STAGE, HEIGHT, WIDTH, 3):
        raise StageFailed(f"backend {backend().name} returned frames of shape {out.frames.shape}")
    folder = f"stages/{k}"
    for name, data in out.artifacts.items():
        ctx.put(f"{folder}/{name}", data)
    ctx.put(f"{folder}/video.mp4", encode_mp4(out.frames, FPS))
    h = options.history_frames if k > 1 else 0
    info = StageInfo(
        plan_id=spec.id, stage=k, instruction=spec.instructions[k - 1], backend=backend().name,
        seed=options.seed or 0, steps=options.steps, text_guidance=options.text_guidance,
        history_guidance=options.history_guidance, history_frames=h, frames=len(out.frames), fps=FPS,
        width=WIDTH, height=HEIGHT, first_frame=0 if k == 1 else FRAMES_PER_STAGE + (k - 2) * (FRAMES_PER_STAGE - h),
        duration_s=round(time.monotonic() - started, 3), backend_state=out.state,
    )
    ctx.put(f"{folder}/stage.json", info.model_dump_json(by_alias=True, indent=2).encode())
    ctx.progress(0.95)
    ctx.put("video.mp4", encode_mp4(_plan_frames(ctx, k), FPS))


def _plan_frames(ctx: JobContext, last_stage: int) -> np.ndarray:
    """Stages 1..last_stage joined, each later stage without the history frames it repeats."""
    h = ctx.spec.options.history_frames
    parts = [decode_frames(ctx.store.get(ctx.spec.id, f"stages/{k}/video.mp4")) for k in range(1, last_stage + 1)]
    return np.concatenate([parts[0]] + [p[h:] for p in parts[1:]])
