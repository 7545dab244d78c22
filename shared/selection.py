"""The select job of a best-of-N stage: score every candidate, adopt the best as the stage, extend the plan video.

It runs on the extractor queue (light CPU work) once every candidate's extraction and execution jobs are done;
the next planner stage continues from the stage it adopted.
"""

from typing import Any

from shared.context import WorkerContext
from shared.jobs import JobContext, run_job
from shared.schemas.commands import RobotCommands
from shared.schemas.common import Problem
from shared.schemas.stage import StageInfo
from shared.schemas.trajectory import HandTrajectory
from shared.scoring import choose, score_candidate
from shared.stages import PROBLEM, SCORE, STAGE_JSON, adopt, candidate_folder, stage_folder, write_plan_video


def select_stage(worker: WorkerContext[object], plan_id: str, job_name: str) -> dict[str, Any]:
    """RQ job: choose the candidate of stage `job.stage` that continues plan `plan_id`."""
    return run_job(worker, plan_id, job_name, _select)


def _select(ctx: JobContext) -> None:
    spec, store, stage = ctx.spec, ctx.store, ctx.job.stage
    assert stage is not None
    infos, scores = [], []
    for candidate in range(1, spec.options.samples + 1):
        folder = candidate_folder(stage, candidate)

        def read(name: str, folder: str = folder) -> bytes | None:
            return store.get(spec.id, f"{folder}/{name}") if store.exists(spec.id, f"{folder}/{name}") else None

        info = StageInfo.model_validate_json(store.get(spec.id, f"{folder}/{STAGE_JSON}"))
        trajectory, commands, problem = read("trajectory.json"), read("commands.json"), read(PROBLEM)
        infos.append(info)
        scores.append(
            score_candidate(
                stage,
                candidate,
                info.seed,
                HandTrajectory.model_validate_json(trajectory) if trajectory else None,
                RobotCommands.model_validate_json(commands) if commands else None,
                Problem.model_validate_json(problem).detail if problem else None,
            )
        )
        ctx.progress(0.5 * candidate / spec.options.samples)
    scores = choose(scores)
    for score in scores:
        ctx.put(
            f"{candidate_folder(stage, score.candidate)}/{SCORE}",
            score.model_dump_json(by_alias=True, indent=2).encode(),
        )
    chosen = next(score for score in scores if score.chosen)
    adopt(store, spec.id, stage, chosen.candidate, ctx.put)
    info = infos[chosen.candidate - 1].model_copy(update={"candidates": scores})
    ctx.put(f"{stage_folder(stage)}/{STAGE_JSON}", info.model_dump_json(by_alias=True, indent=2).encode())
    write_plan_video(store, spec.id, spec.options.history_frames, stage, info.fps, ctx.put)
    ctx.state = ctx.state.model_copy(update={"candidates": scores})
    ctx.progress(1.0)
