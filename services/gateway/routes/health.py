"""Liveness and readiness; no API key needed."""

from fastapi import APIRouter
from fastapi.responses import JSONResponse
from redis.exceptions import RedisError
from rq import Worker

from services.gateway.deps import RedisDep, SettingsDep, StoreDep
from services.gateway.problems import problem_response
from shared.queue import QUEUES, queue
from shared.schemas.common import Problem

router = APIRouter(tags=["health"])


@router.get("/healthz")
async def healthz() -> dict[str, str]:
    """The gateway process is alive."""
    return {"status": "ok"}


@router.get("/readyz", responses={503: {"model": Problem, "content": {"application/problem+json": {}}}})
def readyz(redis: RedisDep, store: StoreDep, settings: SettingsDep) -> JSONResponse:
    """Redis answers, at least one worker is registered on every queue, and the artifact store has at least
    `LVP_STORE_MIN_FREE_MB` free (its free bytes are in the answer, and in the problem's detail)."""
    free = store.free_bytes()
    reasons = [shortage] if (shortage := store.shortage(free, settings.store_min_free_mb)) else []
    workers: dict[str, int] = {}
    try:
        redis.ping()
        workers = {name: Worker.count(queue=queue(name, redis)) for name in QUEUES}
    except RedisError as exc:
        reasons.append(f"Redis unreachable: {exc}")
    if missing := [name for name, count in workers.items() if count == 0]:
        reasons.append(f"no worker on queue(s): {', '.join(missing)}")
    if reasons:
        return problem_response(Problem(title="Not ready", status=503, detail="; ".join(reasons)), {"Retry-After": "5"})
    return JSONResponse({"status": "ready", "workers": workers, "store_free_bytes": free})
