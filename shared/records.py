"""Plan records in Redis: the immutable spec written once by the gateway, and the live state (status, phase,
per-job state, error, artifacts) written by workers.

One hash per plan, `lvp:plan:<id>`, so each writer touches only its own fields. Every live-state write goes through
one Lua script that refuses to change a plan that already ended, so a late progress update can never turn a
canceled or failed plan back into a running one. Every write also publishes the plan's id on UPDATES, in the same
atomic step, so that a reader's cache of records (the gateway's) learns of it.

A job attempt's writes are fenced: field `attempt:<job>` holds the number of the job's latest attempt, the same
script compares it with the writer's `Fence`, and a write from an older attempt is refused with Superseded.
"""

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from functools import lru_cache

from redis import Redis

from shared.errors import Superseded
from shared.schemas.common import Problem
from shared.schemas.plan import TERMINAL, JobState, Phase, PlanSpec, Status

# ARGV: force ('1': write also once the plan ended), fence field ('' for none), the attempt it must hold, the
# attempt to set it to ('' to leave it), then field/value pairs.
_GUARDED_HSET = """
local status = redis.call('HGET', KEYS[1], 'status')
if not status then return false end
if ARGV[1] ~= '1' and (status == 'succeeded' or status == 'failed' or status == 'canceled') then return status end
if ARGV[2] ~= '' then
  if (redis.call('HGET', KEYS[1], ARGV[2]) or '0') ~= ARGV[3] then return '#superseded' end
  if ARGV[4] ~= '' then redis.call('HSET', KEYS[1], ARGV[2], ARGV[4]) end
end
redis.call('HSET', KEYS[1], unpack(ARGV, 5))
redis.call('PUBLISH', KEYS[2], KEYS[1])
return status
"""
UPDATES = "lvp:plan-updates"
"""Pub/sub channel: the key (`lvp:plan:<id>`) of every plan record just written or deleted."""


@lru_cache(maxsize=4096)
def text(value: bytes | str) -> str:
    """A Redis reply as text: the clients here answer bytes, redis-py's types also allow str."""
    return value.decode() if isinstance(value, bytes) else value


def _spec(text: str) -> PlanSpec:
    """Specs never change once written, and status polling parses the same one again and again."""
    return PlanSpec.model_validate_json(text)


@lru_cache(maxsize=16384)
def _job_state(text: str) -> JobState:
    """A job's state changes a few times a second at most while it is polled far more often."""
    return JobState.model_validate_json(text)


def now() -> datetime:
    return datetime.now(UTC)


def plan_key(plan_id: str) -> str:
    return f"lvp:plan:{plan_id}"


def owner_key(owner: str, kind: str) -> str:
    return f"lvp:owner:{owner}:{kind}"


@dataclass(frozen=True)
class Fence:
    """Attempt `attempt` (1-based) of job `job`: its writes land only while it is the job's latest attempt."""

    job: str
    attempt: int

    @property
    def field(self) -> str:
        return f"attempt:{self.job}"

    def stale(self, plan_id: str) -> Superseded:
        return Superseded(f"attempt {self.attempt} of {self.job} of plan {plan_id} is not the latest")


@dataclass
class PlanRecord:
    spec: PlanSpec
    status: Status
    phase: Phase
    jobs: dict[str, JobState]
    error: Problem | None
    artifacts: list[str]
    updated_at: datetime

    @property
    def finished(self) -> bool:
        return self.status in TERMINAL


class PlanRecords:
    def __init__(self, redis: Redis, ttl_s: float | None = None) -> None:
        self.redis = redis
        self.ttl_s = int(ttl_s) if ttl_s else None
        self._guarded = redis.register_script(_GUARDED_HSET)

    def create(self, spec: PlanSpec, artifacts: list[str]) -> None:
        fields = {
            "spec": spec.model_dump_json(),
            "status": "queued",
            "phase": "queued",
            "updated_at": spec.created_at.isoformat(),
            "artifacts": json.dumps(artifacts),
        }
        for job in spec.jobs:
            fields[f"job:{job.name}"] = JobState(name=job.name, stage=job.stage).model_dump_json()
        pipe = self.redis.pipeline()
        pipe.hset(plan_key(spec.id), mapping=fields)  # type: ignore[arg-type]  # redis-py's Mapping keys are invariant
        # Score 0 for all: the set orders by id, and ids sort by creation time.
        pipe.zadd(owner_key(spec.owner, spec.kind), {spec.id: 0})
        if self.ttl_s:
            pipe.expire(plan_key(spec.id), self.ttl_s)
        pipe.publish(UPDATES, plan_key(spec.id))
        pipe.execute()

    def get(self, plan_id: str) -> PlanRecord | None:
        return self.parse(self.redis.hgetall(plan_key(plan_id)))

    @staticmethod
    def parse(raw: Mapping[bytes | str, bytes | str]) -> PlanRecord | None:
        """A record from the raw hash (as an async client reads it); None for a missing plan."""
        if not raw:
            return None
        fields = {text(k): text(v) for k, v in raw.items()}
        spec = _spec(fields["spec"])
        jobs = {j.name: _job_state(fields[f"job:{j.name}"]) for j in spec.jobs}
        return PlanRecord(
            spec=spec,
            status=fields["status"],  # type: ignore[arg-type]
            phase=fields["phase"],  # type: ignore[arg-type]
            jobs=jobs,
            error=Problem.model_validate_json(fields["error"]) if fields.get("error") else None,
            artifacts=json.loads(fields["artifacts"]),
            updated_at=datetime.fromisoformat(fields["updated_at"]),
        )

    def delete(self, spec: PlanSpec) -> None:
        pipe = self.redis.pipeline()
        pipe.delete(plan_key(spec.id))
        pipe.zrem(owner_key(spec.owner, spec.kind), spec.id)
        pipe.publish(UPDATES, plan_key(spec.id))
        pipe.execute()

    def _set(
        self,
        plan_id: str,
        fields: dict[str, str],
        force: bool = False,
        fence: Fence | None = None,
        starts: bool = False,
    ) -> str | None:
        """Write live-state fields unless the plan has ended (or `force`). With `fence`, only while its attempt is
        the job's latest (else Superseded); with `starts`, the fence's attempt becomes the latest, if the one before
        it was. Returns the status before the write (None for a missing plan)."""
        fields = {**fields, "updated_at": now().isoformat()}
        guard = ["", "", ""]
        if fence is not None:
            guard = [
                fence.field,
                str(fence.attempt - 1 if starts else fence.attempt),
                str(fence.attempt) if starts else "",
            ]
        args = ["1" if force else "0", *guard, *(x for pair in fields.items() for x in pair)]
        result = self._guarded(keys=[plan_key(plan_id), UPDATES], args=args)
        previous = result.decode() if isinstance(result, bytes) else None
        if previous == "#superseded":
            assert fence is not None
            raise fence.stale(plan_id)
        return previous

    def set_job(self, plan_id: str, job: JobState, force: bool = False, fence: Fence | None = None) -> str | None:
        return self._set(plan_id, {f"job:{job.name}": job.model_dump_json()}, force=force, fence=fence)

    def set_state(
        self,
        plan_id: str,
        status: Status,
        phase: Phase,
        error: Problem | None = None,
        jobs: Iterable[JobState] = (),
        fence: Fence | None = None,
        starts: bool = False,
    ) -> str | None:
        """Move the plan to `status`/`phase` (with these jobs' states in the same write); no-op once it has ended."""
        fields: dict[str, str] = {"status": status, "phase": phase}
        if error is not None:
            fields["error"] = error.model_dump_json(exclude_none=True)
        for job in jobs:
            fields[f"job:{job.name}"] = job.model_dump_json()
        return self._set(plan_id, fields, fence=fence, starts=starts)

    def attempt(self, plan_id: str, job: str) -> int:
        """The number of the job's latest attempt (0 before its first)."""
        value = self.redis.hget(plan_key(plan_id), Fence(job, 0).field)
        return int(value) if value else 0

    def status(self, plan_id: str) -> str | None:
        value = self.redis.hget(plan_key(plan_id), "status")
        return text(value) if value else None

    def set_artifacts(self, plan_id: str, names: list[str], fence: Fence | None = None) -> None:
        """The names the plan's downloads answer for; a fenced write (a job's) lands only while the plan runs."""
        self._set(plan_id, {"artifacts": json.dumps(names)}, force=fence is None, fence=fence)

    def page(self, owner: str, kind: str, cursor: str | None, limit: int) -> list[str]:
        """Ids of the owner's plans (or extractions) older than `cursor` (all when None), newest first."""
        top = f"({cursor}" if cursor else "+"
        ids = self.redis.zrevrangebylex(owner_key(owner, kind), top, "-", start=0, num=limit)
        return [text(i) for i in ids]
