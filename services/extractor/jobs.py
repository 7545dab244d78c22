"""The extractor's job: the plan's video (all stages) to `trajectory.json`.

Inputs from the store: `video.mp4`, and `depth.png` at the plan's root only when the user supplied one (the stub
planner's ground-truth depth under stages/ is never read). Intrinsics are the plan's planner-frame intrinsics
(`spec.intrinsics`, already mapped through the resize/crop) with their source; none means the default field of
view. The hand side is `spec.options.hand`.
"""

from services.extractor.pipeline import Extractor
from shared.jobs import JobContext, run_job
from shared.schemas.plan import ExtractionQuality

VIDEO, DEPTH, TRAJECTORY = "video.mp4", "depth.png", "trajectory.json"

_extractor: Extractor | None = None


def setup() -> None:
    """Load MediaPipe's hand landmarker and the Inspire hand's Pinocchio model once per worker process."""
    global _extractor
    _extractor = Extractor()


def extractor() -> Extractor:
    if _extractor is None:
        setup()
    assert _extractor is not None
    return _extractor


def extract_plan(plan_id: str, job_name: str) -> dict:
    """RQ job: extract the hand trajectory of plan `plan_id`."""
    return run_job(plan_id, job_name, _extract, backend="mediapipe")


def _extract(ctx: JobContext) -> None:
    spec, store = ctx.spec, ctx.store
    video = store.get(spec.id, VIDEO)
    depth = store.get(spec.id, DEPTH) if store.exists(spec.id, DEPTH) else None
    source = spec.intrinsics_source if spec.intrinsics is not None else None
    doc = extractor().extract(video, spec.intrinsics, source, depth, spec.options.hand, on_progress=ctx.progress)
    store.put(spec.id, TRAJECTORY, doc.model_dump_json(by_alias=True).encode())
    assert doc.quality is not None
    # The job's state carries the quality into the status document once the job succeeds.
    ctx.state = ctx.state.model_copy(update={"quality": ExtractionQuality(
        detection_rate=doc.quality.detection_rate, measured_fraction=doc.quality.measured_fraction)})
    ctx.progress(1.0)
