"""The executor's jobs: a plan's execution and replay steps, and executions asked for over HTTP (answered
synchronously).

Every job reads the hand trajectory from the store and writes the commands document there, also when the plan
fails for too few reached waypoints, so that the report stays downloadable.
"""

from collections.abc import Callable
from functools import partial
from typing import Any

from pydantic import ValidationError

from services.executor.errors import ExecutionFailed
from services.executor.execute import execute, warm_up
from services.executor.exports.lerobot_export import lerobot_tar
from services.executor.exports.mcap_export import mcap_bytes
from services.executor.exports.plan_data import PlanData
from services.executor.replay import render_replay
from services.executor.robots import PROFILES
from services.executor.visual_meshes import robot_meshes
from shared.context import WorkerContext
from shared.errors import InvalidInput, LVPError, NotFound, StageFailed
from shared.jobs import JobContext, problem_for, run_job
from shared.schemas.commands import ExecutionRequest, RobotCommands
from shared.schemas.trajectory import HandTrajectory
from shared.settings import Settings
from shared.stages import PROBLEM, candidate_folder
from shared.store import Store
from shared.video import encode_mp4

BACKEND = "pinocchio"
REPLAY_BACKEND = "pyrender"


Executor = WorkerContext[None]
"""The executor's worker context: its core, the robot models and meshes, is loaded in place (cached per process
by services.executor.model and visual_meshes), so the context holds none."""


def setup(settings: Settings) -> None:
    """Load every robot model, and the meshes the replay draws, once per worker process."""
    warm_up()
    for name in PROFILES:
        robot_meshes(name)


def execute_plan(worker: Executor, plan_id: str, job_name: str) -> dict[str, Any]:
    """RQ job: the executor step of a plan's chain -> commands.json."""
    return run_job(worker, plan_id, job_name, _execute_plan, backend=BACKEND)


def _execute_plan(ctx: JobContext) -> None:
    options = ctx.spec.options
    ctx.progress(0.05)
    _run_and_store(
        ctx.store,
        ctx.plan_id,
        {"robot": options.robot, "calibration": options.calibration, "table_height": options.table_height},
        lambda data: ctx.put("commands.json", data),
    )


def execute_candidate(worker: Executor, plan_id: str, job_name: str) -> dict[str, Any]:
    """RQ job: commands for candidate `job.candidate` of stage `job.stage` (executor-<k>-<i>). Nothing to do when
    its extraction found no hand; too few reached waypoints keep their commands (the score reads them)."""
    return run_job(worker, plan_id, job_name, _execute_candidate, backend=BACKEND)


def _execute_candidate(ctx: JobContext) -> None:
    assert ctx.job.stage is not None and ctx.job.candidate is not None
    folder = candidate_folder(ctx.job.stage, ctx.job.candidate)
    if not ctx.store.exists(ctx.plan_id, f"{folder}/trajectory.json"):
        return
    options = ctx.spec.options
    try:
        _run_and_store(
            ctx.store,
            ctx.plan_id,
            {"robot": options.robot, "calibration": options.calibration, "table_height": options.table_height},
            lambda data: ctx.put(f"{folder}/commands.json", data),
            folder,
        )
    except ExecutionFailed:
        return
    except StageFailed as error:
        problem = problem_for(error, f"/v1/plans/{ctx.plan_id}/artifacts/{folder}/commands.json")
        ctx.put(f"{folder}/{PROBLEM}", problem.model_dump_json(exclude_none=True).encode())


def replay_plan(worker: Executor, plan_id: str, job_name: str) -> dict[str, Any]:
    """RQ job: the step after the executor -> replay.mp4 (the robot over the plan) and replay_sbs.mp4."""
    return run_job(worker, plan_id, job_name, _replay_plan, backend=REPLAY_BACKEND)


def _replay_plan(ctx: JobContext) -> None:
    plan = PlanData.load(ctx.store, ctx.plan_id)
    replay, side_by_side = render_replay(
        plan.frames,
        plan.frame_times,
        plan.commands,
        plan.trajectory.intrinsics,
        on_frame=lambda f: ctx.progress(0.9 * f),
    )
    ctx.put("replay.mp4", encode_mp4(replay, plan.trajectory.fps))
    ctx.put("replay_sbs.mp4", encode_mp4(side_by_side, plan.trajectory.fps))


EXPORTS = {"mcap": "exports/plan.mcap", "lerobot": "exports/lerobot.tar"}
"""Where each export format is written; exports are derived from the artifacts and not listed in the manifest."""


def export_plan(worker: Executor, plan_id: str, export_format: str) -> dict[str, Any]:
    """RQ job behind GET /v1/plans/{id}/export, beside the plan's chain: write the export to the store. Returns
    {"artifact": name} or {"problem": ...}."""
    result = run_job(worker, plan_id, f"export-{export_format}", partial(_export, export_format=export_format))
    problem = _side_problem(result, f"/v1/plans/{plan_id}/export")
    return {"problem": problem} if problem else {"artifact": EXPORTS[export_format]}


def _export(ctx: JobContext, export_format: str) -> None:
    plan = PlanData.load(ctx.store, ctx.plan_id)
    data = mcap_bytes(plan) if export_format == "mcap" else lerobot_tar(plan, " then ".join(ctx.spec.instructions))
    # Not ctx.put: an export is derived from the listed artifacts, and is not listed itself.
    ctx.store.put(ctx.plan_id, EXPORTS[export_format], data)


def execute_for_plan(worker: Executor, plan_id: str, name: str, fields: dict[str, Any]) -> dict[str, Any]:
    """RQ job behind POST /v1/plans/{id}/executions: re-plan execution from the plan's trajectory, store it as
    the new artifact `name` (beside the plan's others, which it never changes): a job beside the plan's chain
    (shared.jobs.SideJobContext). Returns {"artifact": name} or {"problem": ..., "artifact": name or None}."""
    result = run_job(worker, plan_id, name, partial(_execute_again, name=name, fields=fields), backend=BACKEND)
    problem = _side_problem(result, f"/v1/plans/{plan_id}/executions")
    if problem:
        return {"problem": problem, "artifact": name if worker.store.exists(plan_id, name) else None}
    return {"artifact": name}


def _side_problem(result: dict[str, Any], instance: str) -> dict[str, Any] | None:
    """Why a job beside the chain did not succeed: its failure, or its plan was removed before it ran."""
    if result["status"] == "succeeded":
        return None
    gone = problem_for(NotFound(f"plan {result['plan_id']} was removed"), instance).model_dump(exclude_none=True)
    problem: dict[str, Any] = result.get("problem", gone)
    return problem


def _execute_again(ctx: JobContext, name: str, fields: dict[str, Any]) -> None:
    _run_and_store(ctx.store, ctx.plan_id, fields, lambda data: ctx.put(name, data))


def execute_document(worker: Executor, request: dict[str, Any]) -> dict[str, Any]:
    """RQ job behind POST /v1/executions: returns {"commands": ...} or {"problem": ..., "commands"?: ...}."""
    try:
        commands = execute(_request(request))
    except ExecutionFailed as error:
        return {"problem": _problem(error), "commands": error.commands.model_dump(mode="json", by_alias=True)}
    except LVPError as error:
        return {"problem": _problem(error)}
    return {"commands": commands.model_dump(mode="json", by_alias=True)}


def _problem(error: LVPError) -> dict[str, Any]:
    return problem_for(error, "/v1/executions").model_dump(exclude_none=True)


def _request(fields: dict[str, Any]) -> ExecutionRequest:
    try:
        return ExecutionRequest.model_validate(fields)
    except ValidationError as exc:
        first = exc.errors(include_url=False)[0]
        raise InvalidInput(f"{'.'.join(str(p) for p in first['loc'])}: {first['msg']}") from None


def _run_and_store(
    store: Store, plan_id: str, fields: dict[str, Any], put: Callable[[bytes], None], folder: str = ""
) -> RobotCommands:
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
