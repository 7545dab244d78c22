"""Exports of a plan in the field's formats: a ROS 2 MCAP file, or a one-episode LeRobot dataset (tar).

The executor builds them (it holds the robot models and the format libraries) over the queue, as for executions;
the gateway serves the file it wrote.
"""

from typing import Annotated, Literal

from fastapi import APIRouter, Query, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse

from services.gateway.artifact_response import artifact_response
from services.gateway.deps import AnswersDep, PlanDep, StoreDep
from services.gateway.executor_answers import ask_executor
from services.gateway.routes.resources import problems
from shared.errors import NotFound, Relayed

router = APIRouter(tags=["exports"])

ExportFormat = Literal["mcap", "lerobot"]
MEDIA_TYPES = {"mcap": "application/x-mcap", "lerobot": "application/x-tar"}
SUFFIXES = {"mcap": "mcap", "lerobot": "tar"}
RESPONSES = {**problems(503), 200: {"content": {m: {} for m in MEDIA_TYPES.values()}, "description": "the export file"}}


@router.get("/v1/plans/{id}/export", response_class=FileResponse, responses=RESPONSES)
async def export_plan(
    plan: PlanDep,
    store: StoreDep,
    answers: AnswersDep,
    export_format: Annotated[
        ExportFormat,
        Query(
            alias="format",
            description=(
                "`mcap`: ROS 2 MCAP (JointTrajectory for arm and hand, PoseStamped wrist path, CompressedImage frames, "
                "/tf calibration); `lerobot`: a LeRobot v3.0 dataset of one episode, as a tar archive."
            ),
        ),
    ],
) -> Response:
    """The plan's robot commands, wrist path, video and calibration in a format robotics tools read. 404 until
    the plan's commands exist."""
    if "commands.json" not in plan.artifacts:
        raise NotFound(f"plan {plan.spec.id} has no robot commands (yet; status {plan.status})")
    answer = await run_in_threadpool(
        ask_executor, answers, "services.executor.jobs.export_plan", plan.spec.id, export_format
    )
    if "problem" in answer:
        raise Relayed(answer["problem"])
    return await run_in_threadpool(
        artifact_response,
        store,
        plan.spec.id,
        answer["artifact"],
        MEDIA_TYPES[export_format],
        f"{plan.spec.id}.{SUFFIXES[export_format]}",
    )
