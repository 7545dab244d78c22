"""/v1/plans: submit and list plans; status, cancel and downloads come from routes/resources.py."""

import secrets
from typing import Annotated

from fastapi import APIRouter, Query, Request, Response
from fastapi.concurrency import run_in_threadpool

from services.gateway.admission import admit
from services.gateway.deps import CallerDep, PlanDep, RecordsDep, RedisDep, SettingsDep, StoreDep
from services.gateway.idempotency import fingerprint
from services.gateway.images import depth_png, to_planner_frame
from services.gateway.openapi_bodies import PLAN_REQUEST_BODY
from services.gateway.routes.resources import ERRORS, problems, read_routes
from services.gateway.submissions import check_intrinsics, check_webhook, read_plan_submission
from services.gateway.submit import accept
from shared.geometry import default_intrinsics
from shared.ids import new_id
from shared.plan_view import plan_view
from shared.queue import plan_chain
from shared.records import now
from shared.schemas.common import ImageTransform, Intrinsics
from shared.schemas.plan import Plan, PlanPage, PlanSpec

router = APIRouter(prefix="/v1/plans", tags=["plans"])


@router.post(
    "",
    status_code=202,
    response_model=Plan,
    openapi_extra=PLAN_REQUEST_BODY,
    responses=problems(400, 409, 413, 415, 429, 503, 507),
)
async def create_plan(
    request: Request,
    response: Response,
    caller: CallerDep,
    settings: SettingsDep,
    records: RecordsDep,
    store: StoreDep,
    redis: RedisDep,
) -> Plan:
    """Submit a plan: one image, one instruction per stage. Answers 202; poll the Location.

    With an `Idempotency-Key` header, a retry of the same request returns the same plan."""
    await run_in_threadpool(admit, redis, settings, caller.owner)
    submission = await read_plan_submission(request)
    await run_in_threadpool(check_webhook, submission.webhook, settings)
    frame, transform = await run_in_threadpool(to_planner_frame, submission.image)
    options = submission.options
    intrinsics = _planner_intrinsics(options.intrinsics, transform)
    inputs = {"input.png": frame}
    if submission.depth is not None:
        size = (transform.original_width, transform.original_height)
        inputs["depth.png"] = await run_in_threadpool(depth_png, submission.depth, size, transform)

    def build() -> PlanSpec:
        seeded = options if options.seed is not None else options.model_copy(update={"seed": secrets.randbelow(2**32)})
        return PlanSpec(
            id=new_id("pl"),
            owner=caller.owner,
            created_at=now(),
            instructions=submission.instructions,
            options=seeded,
            image=transform,
            intrinsics=intrinsics,
            intrinsics_source="request" if options.intrinsics else "default",
            jobs=plan_chain(len(submission.instructions), options.robot, options.samples),
            webhook=submission.webhook,
        )

    hook = submission.webhook.model_dump_json() if submission.webhook else ""
    key = fingerprint(
        submission.image, submission.depth or b"", *submission.instructions, options.model_dump_json(), hook
    )
    return await accept(request, response, key, build, inputs, settings, records, store, redis, caller.owner)


def _planner_intrinsics(given: Intrinsics | None, transform: ImageTransform) -> Intrinsics:
    """Intrinsics of the planner frame: the request's mapped onto it, else the default. The request's are checked
    against the uploaded image, then once mapped against the planner frame, which is what the extractor checks
    them against: the crop can narrow the field of view below its bound or leave the principal point far off."""
    if given is None:
        return Intrinsics(**default_intrinsics(transform.width, transform.height))
    check_intrinsics(given, transform.original_width, transform.original_height)
    mapped = transform.map_intrinsics(given)
    where = f"cropped and scaled onto the {transform.width}x{transform.height} planner frame, "
    check_intrinsics(mapped, transform.width, transform.height, where)
    return mapped


@router.get("", response_model=PlanPage, responses=ERRORS)
def list_plans(
    caller: CallerDep,
    records: RecordsDep,
    cursor: Annotated[str | None, Query(pattern=r"^[a-z]{2}_[0-9a-z]{26}$")] = None,
    limit: Annotated[int, Query(ge=1, le=100)] = 20,
) -> PlanPage:
    """The caller's plans, newest first."""
    ids = records.page(caller.owner, "plan", cursor, limit + 1)
    items = [plan_view(r) for r in (records.get(i) for i in ids[:limit]) if r is not None]
    return PlanPage(items=items, next_cursor=ids[limit - 1] if len(ids) > limit else None)


router.include_router(read_routes(PlanDep, "plan"))
