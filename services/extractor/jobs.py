"""The extractor's job: the plan's video (all stages) to `trajectory.json`.

Inputs from the store: `video.mp4`, and `depth.png` at the plan's root only when the user supplied one (the stub
planner's ground-truth depth under stages/ is never read). Intrinsics are the plan's planner-frame intrinsics
(`spec.intrinsics`, already mapped through the resize/crop) with their source; none means the default field of
view. The hand side is `spec.options.hand`.

A best-of-N stage's candidate is extracted by `extract_candidate` into its own folder; a candidate in which no hand
is found does not fail the plan: its `problem.json` says why, and it scores 0.
"""

from functools import partial
from typing import Any

from services.extractor.pipeline import Extractor
from shared.context import WorkerContext
from shared.errors import StageFailed
from shared.jobs import JobContext, problem_for, run_job
from shared.schemas.plan import ExtractionQuality
from shared.settings import Settings
from shared.stages import PROBLEM, candidate_folder

VIDEO, DEPTH, TRAJECTORY = "video.mp4", "depth.png", "trajectory.json"


def setup(settings: Settings) -> Extractor:
    """The worker's core: MediaPipe's hand landmarker and the Inspire hand's Pinocchio model, loaded once per
    worker process."""
    return Extractor(settings.hand_model)


def extract_plan(worker: WorkerContext[Extractor], plan_id: str, job_name: str) -> dict[str, Any]:
    """RQ job: extract the hand trajectory of plan `plan_id`."""
    return run_job(worker, plan_id, job_name, partial(_extract, extractor=worker.core), backend="mediapipe")


def _extract(ctx: JobContext, extractor: Extractor) -> None:
    spec, store = ctx.spec, ctx.store
    video = store.get(spec.id, VIDEO)
    depth = store.get(spec.id, DEPTH) if store.exists(spec.id, DEPTH) else None
    source = spec.intrinsics_source if spec.intrinsics is not None else None
    doc = extractor.extract(video, spec.intrinsics, source, depth, spec.options.hand, on_progress=ctx.progress)
    ctx.events.frames = len(doc.frames)
    ctx.put(TRAJECTORY, doc.model_dump_json(by_alias=True).encode())
    assert doc.quality is not None
    # The job's state carries the quality into the status document once the job succeeds.
    ctx.state = ctx.state.model_copy(update={"quality": ExtractionQuality.of(doc.quality)})
    ctx.progress(1.0)


def extract_candidate(worker: WorkerContext[Extractor], plan_id: str, job_name: str) -> dict[str, Any]:
    """RQ job: extract candidate `job.candidate` of stage `job.stage` (extractor-<k>-<i>)."""
    return run_job(worker, plan_id, job_name, partial(_extract_candidate, extractor=worker.core), backend="mediapipe")


def _extract_candidate(ctx: JobContext, extractor: Extractor) -> None:
    spec, store = ctx.spec, ctx.store
    assert ctx.job.stage is not None and ctx.job.candidate is not None
    folder = candidate_folder(ctx.job.stage, ctx.job.candidate)
    # The user's depth is of the plan's first frame: only stage 1's candidates start from it.
    depth = store.get(spec.id, DEPTH) if ctx.job.stage == 1 and store.exists(spec.id, DEPTH) else None
    source = spec.intrinsics_source if spec.intrinsics is not None else None
    try:
        doc = extractor.extract(
            store.get(spec.id, f"{folder}/{VIDEO}"),
            spec.intrinsics,
            source,
            depth,
            spec.options.hand,
            on_progress=ctx.progress,
        )
    except StageFailed as error:
        problem = problem_for(error, f"/v1/plans/{spec.id}/artifacts/{folder}/{VIDEO}")
        ctx.put(f"{folder}/{PROBLEM}", problem.model_dump_json(exclude_none=True).encode())
        return
    ctx.events.frames = len(doc.frames)
    ctx.put(f"{folder}/{TRAJECTORY}", doc.model_dump_json(by_alias=True).encode())
    ctx.progress(1.0)
