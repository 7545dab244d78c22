"""Routes that plans and extractions share: status, status events, cancel, and artifact downloads."""

from typing import Annotated, Any

from fastapi import APIRouter, Path, Request, Response
from fastapi.responses import FileResponse, StreamingResponse

from services.gateway import events
from services.gateway.artifact_response import artifact_response
from services.gateway.deps import RecordsDep, RedisDep, StoreDep, load_record
from services.gateway.views import plan_view
from shared.errors import Conflict, NotFound
from shared.queue import cancel_chain
from shared.records import PlanRecord
from shared.schemas.common import Problem
from shared.schemas.plan import TERMINAL, Plan
from shared.store import Store, check_name, content_type

ERRORS: dict[int | str, dict[str, Any]] = {
    code: {"model": Problem, "content": {"application/problem+json": {}}} for code in (401, 404, 422)
}
POLL_AFTER_S = "2"
ARTIFACT_RESPONSES = {
    **ERRORS,
    200: {"content": {"application/octet-stream": {}}},
    307: {"description": "With an S3 store and `LVP_S3_PRESIGN=true`: to a presigned URL of the artifact"},
}
EVENT_RESPONSES = {
    **ERRORS,
    200: {
        "content": {events.MEDIA_TYPE: {"schema": {"type": "string"}}},
        "description": "`status` events, each a status document (Plan) as JSON",
    },
}


def problems(*codes: int) -> dict[int | str, dict[str, Any]]:
    return {**ERRORS, **{code: ERRORS[422] for code in codes}}


def _artifact(record: PlanRecord, store: Store, name: str) -> Response:
    check_name(name)
    if name not in record.artifacts:
        raise NotFound(f"{record.spec.kind} {record.spec.id} has no artifact {name!r} (yet)")
    return artifact_response(store, record.spec.id, name, content_type(name))


def read_routes(dependency: Any, what: str) -> APIRouter:
    """Status, cancel and downloads for one kind of resource; `dependency` loads the caller's record or 404s."""
    router = APIRouter()

    @router.get("/{id}", response_model=Plan, responses=ERRORS)
    async def get_status(request: Request, resource_id: Annotated[str, Path(alias="id")]) -> Response:
        """Status, phase, progress, per-stage state, timings, error and artifact links."""
        # The hot polling route: the record is loaded without a dependency of its own, and its document is rendered
        # once per version of the record (FastAPI does not validate it again).
        record = await load_record(request, resource_id, what)
        headers = {"Retry-After": POLL_AFTER_S} if record.status not in TERMINAL else None
        return Response(request.app.state.record_cache.document(record), media_type="application/json", headers=headers)

    @router.get("/{id}/events", response_class=StreamingResponse, responses=EVENT_RESPONSES)
    async def get_events(request: Request, resource_id: Annotated[str, Path(alias="id")]) -> StreamingResponse:
        """Server-sent events instead of polling: a `status` event with the status document now and at every
        change, until the plan is terminal and none of its jobs still runs."""
        record = await load_record(request, resource_id, what)
        stream = events.stream_status(request, request.app.state.record_cache, record.spec.id)
        return StreamingResponse(stream, media_type=events.MEDIA_TYPE, headers=events.HEADERS)

    @router.post("/{id}/cancel", status_code=202, response_model=Plan, responses=problems(409))
    def cancel(
        record: dependency,
        records: RecordsDep,
        redis: RedisDep,
        store: StoreDep,
    ) -> Plan:
        """Cancel: queued jobs never start; a running job stops at its next frame or step."""
        if record.finished:
            raise Conflict(f"{what} {record.spec.id} already {record.status}")
        queued = [s.model_copy(update={"status": "canceled"}) for s in record.jobs.values() if s.status == "queued"]
        # One write, so that no reader sees the plan canceled with jobs still queued (an event stream may end at
        # this very write, once no job of the plan is running). Under the plan's lock, like every move to a terminal
        # status, so that no job's write is halfway when the plan ends.
        with store.lock(record.spec.id):
            records.set_state(record.spec.id, "canceled", record.phase, jobs=queued)
        cancel_chain(redis, record.spec)
        updated = records.get(record.spec.id)
        assert updated is not None
        return plan_view(updated)

    @router.get("/{id}/video", response_class=FileResponse, responses=ARTIFACT_RESPONSES)
    def get_video(record: dependency, store: StoreDep) -> Response:
        """The video: H.264 High, yuv420p, faststart (for plans); supports HTTP Range."""
        return _artifact(record, store, "video.mp4")

    @router.get("/{id}/trajectory", response_class=FileResponse, responses=ARTIFACT_RESPONSES)
    def get_trajectory(record: dependency, store: StoreDep) -> Response:
        """The hand trajectory (lvp.hand_trajectory/v1)."""
        return _artifact(record, store, "trajectory.json")

    @router.get("/{id}/commands", response_class=FileResponse, responses=ARTIFACT_RESPONSES)
    def get_commands(record: dependency, store: StoreDep) -> Response:
        """The robot commands (lvp.robot_commands/v1)."""
        return _artifact(record, store, "commands.json")

    @router.get("/{id}/artifacts/{name:path}", response_class=FileResponse, responses=ARTIFACT_RESPONSES)
    def get_artifact(record: dependency, store: StoreDep, name: str) -> Response:
        """Any artifact listed in the manifest, by its name (e.g. stages/1/video.mp4)."""
        return _artifact(record, store, name)

    return router
