"""The executor's jobs: a plan's execution step, and executions asked for over HTTP (answered synchronously).

Every job reads the hand trajectory from the store and writes the commands document there, also when the plan
fails for too few reached waypoints, so that the report stays downloadable.
"""

from collections.abc import Callable

from pydantic import ValidationError

from services.executor.errors import ExecutionFailed
from services.executor.execute import execute, warm_up
from shared.errors import InvalidInput, LVPError, StageFailed
from shared.jobs import JobContext, current_connection, problem_for, publish_artifacts, run_job
from shared.records import PlanRecords
from shared.schemas.commands import ExecutionRequest, RobotCommands
from shared.schemas.trajectory import HandTrajectory
from shared.settings import get_settings
from shared.stages import PROBLEM, candidate_folder
from shared.store import LocalStore, open_store

BACKEND = "pinocchio"


def setup() -> None:
    """Load every robot model once per worker process."""
    warm_up()


def execute_plan(plan_id: str, job_name: str) -> dict:
    """RQ job: the executor step of a plan's chain -> commands.json."""
    return run_job(plan_id, job_name, _execute_plan, backend=BACKEND)


def _execute_plan(ctx: JobContext) -> None:
    options = ctx.spec.options
    ctx.progress(0.05)
    _run_and_store(ctx.store, ctx.plan_id, {"robot": options.robot, "calibration": options.calibration},
                   lambda data: ctx.put("commands.json", data))


def execute_candidate(plan_id: str, job_name: str) -> dict:
    """RQ job: commands for candidate `job.candidate` of stage `job.stage` (executor-<k>-<i>). Nothing to do when
    its extraction found no hand; too few reached waypoints keep their commands (the score reads them)."""
    return run_job(plan_id, job_name, _execute_candidate, backend=BACKEND)


def _execute_candidate(ctx: JobContext) -> None:
    assert ctx.job.stage is not None and ctx.job.candidate is not None
    folder = candidate_folder(ctx.job.stage, ctx.job.candidate)
    if not ctx.store.exists(ctx.plan_id, f"{folder}/trajectory.json"):
        return
    options = ctx.spec.options
    try:
        _run_and_store(ctx.store, ctx.plan_id, {"robot": options.robot, "calibration": options.calibration},
                       lambda data: ctx.put(f"{folder}/commands.json", data), folder)
    except ExecutionFailed:
        return
    except StageFailed as error:
        problem = problem_for(error, f"/v1/plans/{ctx.plan_id}/artifacts/{folder}/commands.json")
        ctx.put(f"{folder}/{PROBLEM}", problem.model_dump_json(exclude_none=True).encode())


def execute_for_plan(plan_id: str, name: str, fields: dict) -> dict:
    """RQ job behind POST /v1/plans/{id}/executions: re-plan execution from the plan's trajectory, store it as
    the new artifact `name` (beside the terminal plan's others, which it never changes). Returns
    {"artifact": name} or {"problem": ...}."""
    store = open_store(get_settings().store)
    records = PlanRecords(current_connection())

    def put(data: bytes) -> None:
        with store.lock(plan_id):
            store.put(plan_id, name, data)
            publish_artifacts(store, records, plan_id, changed=[name])

    try:
        _run_and_store(store, plan_id, fields, put)
    except LVPError as error:
        problem = problem_for(error, f"/v1/plans/{plan_id}/executions").model_dump(exclude_none=True)
        return {"problem": problem, "artifact": name if store.exists(plan_id, name) else None}
    return {"artifact": name}


def execute_document(request: dict) -> dict:
    """RQ job behind POST /v1/executions: returns {"commands": ...} or {"problem": ..., "commands"?: ...}."""
    try:
        commands = execute(_request(request))
    except ExecutionFailed as error:
        return {"problem": _problem(error), "commands": error.commands.model_dump(mode="json", by_alias=True)}
    except LVPError as error:
        return {"problem": _problem(error)}
    return {"commands": commands.model_dump(mode="json", by_alias=True)}


def _problem(error: LVPError) -> dict:
    return problem_for(error, "/v1/executions").model_dump(exclude_none=True)


def _request(fields: dict) -> ExecutionRequest:
    try:
        return ExecutionRequest.model_validate(fields)
    except ValidationError as exc:
        first = exc.errors(include_url=False)[0]
        raise InvalidInput(f"{'.'.join(str(p) for p in first['loc'])}: {first['msg']}") from None


def _run_and_store(store: LocalStore, plan_id: str, fields: dict, put: Callable[[bytes], None],
                   folder: str = "") -> RobotCommands:
    """Execute the trajectory in `folder` (the plan's root by default); `put` stores the commands document, also
    that of a failed execution."""
    trajectory = HandTrajectory.model_validate_json(store.get(plan_id, f"{folder}/trajectory.json".lstrip("/")))
    try:
        commands = execute(_request({**fields, "trajectory": trajectory}))
    except ExecutionFailed as error:
        put(error.commands.model_dump_json(by_alias=True, indent=2).encode())
        raise
    put(commands.model_dump_json(by_alias=True, indent=2).encode())
    return commands
