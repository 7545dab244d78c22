"""A plan record as a client sees it: overall progress, current stage, timings and links."""

from datetime import datetime

from shared.records import PlanRecord
from shared.schemas.plan import TERMINAL, CandidateView, JobState, Plan, StageCandidates, Status, Timings
from shared.stages import candidate_folder

# Routes that serve well-known artifacts by a short name.
NAMED_ARTIFACTS = {"video.mp4": "video", "trajectory.json": "trajectory", "commands.json": "commands"}
CANDIDATE_ARTIFACTS = {
    "video.mp4": "video",
    "trajectory.json": "trajectory",
    "commands.json": "commands",
    "score.json": "score",
}


def _seconds(start: datetime | None, end: datetime | None) -> float | None:
    return round((end - start).total_seconds(), 3) if start and end else None


def _span(states: list[JobState], until: datetime) -> float | None:
    starts = [s.started_at for s in states if s.started_at]
    if not starts:
        return None
    ends = [s.finished_at for s in states if s.finished_at]
    running = any(s.status == "running" for s in states)
    return _seconds(min(starts), until if running or not ends else max(ends))


def _combined(states: list[JobState]) -> Status:
    """One status for a candidate's jobs: the first of failed, canceled, running that any has, else succeeded
    when all have, else queued."""
    statuses = {s.status for s in states}
    for status in ("failed", "canceled", "running"):
        if status in statuses:
            return status
    if statuses == {"succeeded"}:
        return "succeeded"
    return "running" if "succeeded" in statuses else "queued"


def _candidates(record: PlanRecord, root: str) -> list[StageCandidates]:
    """Each best-of-N stage's candidates: their jobs' status, their scores once the select job chose, links."""
    spec, jobs = record.spec, record.jobs
    if spec.options.samples <= 1:
        return []
    artifacts = set(record.artifacts)
    stages = []
    for k in range(1, len(spec.instructions) + 1):
        select = jobs.get(f"select-{k}")
        scores = {score.candidate: score for score in (select.candidates or [])} if select else {}
        views = []
        for i in range(1, spec.options.samples + 1):
            folder = candidate_folder(k, i)
            states = [jobs[name] for name in (f"extractor-{k}-{i}", f"executor-{k}-{i}") if name in jobs]
            links = {
                short: f"{root}/artifacts/{folder}/{name}"
                for name, short in CANDIDATE_ARTIFACTS.items()
                if f"{folder}/{name}" in artifacts
            }
            views.append(CandidateView(candidate=i, status=_combined(states), score=scores.get(i), links=links))
        chosen = next((score.candidate for score in scores.values() if score.chosen), None)
        stages.append(StageCandidates(stage=k, chosen=chosen, candidates=views))
    return stages


def plan_json(record: PlanRecord) -> bytes:
    return plan_view(record).model_dump_json(by_alias=True).encode()


def plan_view(record: PlanRecord) -> Plan:
    """The client's view of a record: a function of the record alone (timings run to its last update), so one
    rendering serves every poll until the record changes."""
    spec, jobs = record.spec, record.jobs
    states = [jobs[j.name] for j in spec.jobs]
    stages = [jobs[j.name] for j in spec.jobs if j.queue == "planner"]
    total_weight = sum(j.weight for j in spec.jobs) or 1.0
    done = sum(j.weight * (1.0 if jobs[j.name].status == "succeeded" else jobs[j.name].progress) for j in spec.jobs)
    end = record.updated_at
    current = next((s.stage for s in stages if s.status in ("running", "queued")), None)
    root = spec.path
    links = {"self": root}
    if record.status not in TERMINAL:
        links["cancel"] = f"{root}/cancel"
    for name in record.artifacts:
        short = NAMED_ARTIFACTS.get(name)
        links[short or name] = f"{root}/{short}" if short else f"{root}/artifacts/{name}"
    first_start = min((s.started_at for s in states if s.started_at), default=None)
    return Plan(
        id=spec.id,
        kind=spec.kind,
        status=record.status,
        phase=record.phase,
        stage=current if record.phase == "planning" else None,
        num_stages=len(stages),
        progress=round(1.0 if record.status == "succeeded" else min(done / total_weight, 1.0), 4),
        instructions=spec.instructions,
        options=spec.options,
        stages=stages,
        candidates=_candidates(record, root),
        extraction=jobs.get("extractor"),
        execution=jobs.get("executor"),
        backends={j.name.split("-")[0]: jobs[j.name].backend for j in spec.jobs if jobs[j.name].backend},
        timings=Timings(
            queued_s=_seconds(spec.created_at, first_start),
            planning_s=_span(stages, end),
            extracting_s=_span([jobs["extractor"]], end) if "extractor" in jobs else None,
            executing_s=_span([jobs["executor"]], end) if "executor" in jobs else None,
            total_s=_seconds(spec.created_at, end),
        ),
        error=record.error,
        created_at=spec.created_at,
        updated_at=record.updated_at,
        links=links,
    )
