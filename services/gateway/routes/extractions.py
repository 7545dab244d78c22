"""/v1/extractions: the hand trajectory (and robot commands) of a video the user brings, e.g. a human
demonstration recorded by hand. Same status and download routes as plans."""

from fastapi import APIRouter, Request, Response
from fastapi.concurrency import run_in_threadpool

from services.gateway.admission import admit
from services.gateway.deps import CallerDep, ExtractionDep, RecordsDep, RedisDep, SettingsDep, StoreDep
from services.gateway.idempotency import fingerprint
from services.gateway.images import depth_png
from services.gateway.openapi_bodies import EXTRACTION_REQUEST_BODY
from services.gateway.routes.resources import problems, read_routes
from services.gateway.submissions import check_intrinsics, check_webhook, read_extraction_submission
from services.gateway.submit import accept
from services.gateway.videos import check_video
from shared.geometry import default_intrinsics
from shared.ids import new_id
from shared.queue import extraction_chain
from shared.records import now
from shared.schemas.common import Intrinsics
from shared.schemas.plan import Plan, PlanSpec

router = APIRouter(prefix="/v1/extractions", tags=["extractions"])


@router.post(
    "",
    status_code=202,
    response_model=Plan,
    openapi_extra=EXTRACTION_REQUEST_BODY,
    responses=problems(400, 409, 413, 415, 429, 503, 507),
)
async def create_extraction(
    request: Request,
    response: Response,
    caller: CallerDep,
    settings: SettingsDep,
    records: RecordsDep,
    store: StoreDep,
    redis: RedisDep,
) -> Plan:
    """Submit a video (MP4/MOV): answers 202; poll the Location for its trajectory and commands."""
    await run_in_threadpool(admit, redis, settings, caller.owner)
    submission = await read_extraction_submission(request)
    await run_in_threadpool(check_webhook, submission.webhook, settings)
    video = await run_in_threadpool(check_video, submission.video)
    options = submission.options
    if options.intrinsics is not None:
        check_intrinsics(options.intrinsics, video.width, video.height)
    inputs = {"video.mp4": video.data}
    if submission.depth is not None:
        inputs["depth.png"] = await run_in_threadpool(depth_png, submission.depth, (video.width, video.height))

    def build() -> PlanSpec:
        return PlanSpec(
            id=new_id("ex"),
            kind="extraction",
            owner=caller.owner,
            created_at=now(),
            instructions=[],
            options=options,
            intrinsics=options.intrinsics or Intrinsics(**default_intrinsics(video.width, video.height)),
            intrinsics_source="request" if options.intrinsics else "default",
            jobs=extraction_chain(options.robot),
            webhook=submission.webhook,
        )

    hook = submission.webhook.model_dump_json() if submission.webhook else ""
    key = fingerprint(submission.video, submission.depth or b"", options.model_dump_json(), hook)
    return await accept(request, response, key, build, inputs, settings, records, store, redis, caller.owner)


router.include_router(read_routes(ExtractionDep, "extraction"))
