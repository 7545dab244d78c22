"""Dependencies shared by the routes, as `Annotated` aliases.

They are `async def` so that FastAPI runs them on the event loop instead of hopping to its thread pool; records
come from the gateway's record cache (services.gateway.record_cache), which reads Redis with the async client."""

import hashlib
import hmac
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Path, Request
from redis import Redis

from shared.errors import NotFound, Unauthorized
from shared.records import PlanRecord, PlanRecords
from shared.settings import Settings
from shared.store import Store, check_plan_id


@dataclass(frozen=True)
class Caller:
    owner: str
    """Digest of the caller's API key ("anonymous" where the settings allow no key)."""


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_redis(request: Request) -> Redis:
    return request.app.state.redis


async def get_answers(request: Request) -> Redis:
    """The client that waits on executor answers (blocking reads of up to ANSWER_TIMEOUT_S)."""
    return request.app.state.answers


async def get_records(request: Request) -> PlanRecords:
    return request.app.state.records


async def get_store(request: Request) -> Store:
    return request.app.state.store


SettingsDep = Annotated[Settings, Depends(get_settings)]
RedisDep = Annotated[Redis, Depends(get_redis)]
AnswersDep = Annotated[Redis, Depends(get_answers)]
RecordsDep = Annotated[PlanRecords, Depends(get_records)]
StoreDep = Annotated[Store, Depends(get_store)]


def owner_of(key: str) -> str:
    return hashlib.sha256(key.encode()).hexdigest()[:32]


def authenticate(request: Request) -> Caller:
    """The caller of `request` by its API key. A plain function, not a dependency of its own: the status route,
    which clients poll, resolves one dependency instead of a chain of three."""
    header = request.headers.get("authorization", "")
    scheme, _, key = header.partition(" ")
    if scheme.lower() != "bearer" or not key.strip():
        if request.app.state.settings.allow_anonymous and not header:
            return Caller(owner="anonymous")
        raise Unauthorized("send an API key as `Authorization: Bearer <key>`")
    key = key.strip()
    # Compare against every key without stopping early, so timing does not tell which prefix matched.
    matched = False
    for accepted in request.app.state.api_keys:
        matched |= hmac.compare_digest(key.encode(), accepted.encode())
    if not matched:
        raise Unauthorized("the API key is not valid")
    return Caller(owner=owner_of(key))


async def get_caller(request: Request) -> Caller:
    return authenticate(request)


CallerDep = Annotated[Caller, Depends(get_caller)]


async def load_record(request: Request, resource_id: str, kind: str) -> PlanRecord:
    """The caller's plan (or extraction), or 404: another owner's looks exactly like a missing one."""
    caller = authenticate(request)
    check_plan_id(resource_id)
    record = await request.app.state.record_cache.get(resource_id)
    if record is None or record.spec.owner != caller.owner or record.spec.kind != kind:
        raise NotFound(f"no {kind} {resource_id!r}")
    return record


def _resource(kind: str) -> Callable[..., Awaitable[PlanRecord]]:
    async def load(request: Request, resource_id: Annotated[str, Path(alias="id")]) -> PlanRecord:
        return await load_record(request, resource_id, kind)

    return load


PlanDep = Annotated[PlanRecord, Depends(_resource("plan"))]
ExtractionDep = Annotated[PlanRecord, Depends(_resource("extraction"))]
