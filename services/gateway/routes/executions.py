"""Executions: robot commands from a hand trajectory, answered synchronously (IK takes milliseconds).

The gateway does not import Pinocchio: it hands the request to an executor worker over the queue and waits for
its answer, so the executor's models stay loaded in one place.
"""

import json
from typing import Annotated

from fastapi import APIRouter, Body
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse

from services.gateway.deps import AnswersDep, PlanDep, RedisDep, StoreDep
from services.gateway.executor_answers import ask_executor
from services.gateway.routes.resources import ERRORS
from shared.errors import Conflict, Relayed
from shared.schemas.commands import ExecutionOptions, ExecutionRequest, RobotCommands

router = APIRouter(tags=["executions"])
MAX_REQUEST_BYTES = 16 * 1024 * 1024
"""A trajectory of the longest video an extraction accepts (2000 frames) is about 6 MiB of JSON."""
RESPONSES = {**ERRORS, 409: ERRORS[422], 503: ERRORS[422]}


@router.post("/v1/executions", response_model=RobotCommands, responses=RESPONSES)
async def create_execution(request: ExecutionRequest, answers: AnswersDep) -> JSONResponse:
    """Robot commands for a hand trajectory (lvp.hand_trajectory/v1) on a robot, with optional calibration and
    the robot's current configuration."""
    answer = await run_in_threadpool(
        ask_executor, answers, "services.executor.jobs.execute_document", request.model_dump(mode="json", by_alias=True)
    )
    if "problem" in answer:
        raise Relayed({**answer["problem"], "report": answer.get("commands")})
    return JSONResponse(answer["commands"])


@router.post("/v1/plans/{id}/executions", response_model=RobotCommands, responses=RESPONSES)
async def create_plan_execution(
    plan: PlanDep, store: StoreDep, redis: RedisDep, answers: AnswersDep, request: Annotated[ExecutionOptions, Body()]
) -> JSONResponse:
    """Execute the plan's trajectory again (e.g. with a new calibration); stored as executions/<n>/commands.json."""
    if "trajectory.json" not in plan.artifacts:
        raise Conflict(f"plan {plan.spec.id} has no trajectory yet (status {plan.status})")
    number = await run_in_threadpool(redis.incr, f"lvp:plan:{plan.spec.id}:executions")
    name = f"executions/{number}/commands.json"
    answer = await run_in_threadpool(
        ask_executor,
        answers,
        "services.executor.jobs.execute_for_plan",
        plan.spec.id,
        name,
        request.model_dump(mode="json"),
    )
    document = store.get(plan.spec.id, name) if answer.get("artifact") else None
    headers = {"Location": f"/v1/plans/{plan.spec.id}/artifacts/{name}"} if document else None
    if "problem" in answer:
        raise Relayed({**answer["problem"], "report": json.loads(document) if document else None})
    assert document is not None
    return JSONResponse(json.loads(document), headers=headers)
