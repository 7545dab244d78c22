"""Accepting a plan or an extraction: store its inputs, its record and its job chain, all or nothing, once per
Idempotency-Key."""

from collections.abc import Callable

from fastapi import Request, Response
from fastapi.concurrency import run_in_threadpool
from redis import Redis

from services.gateway import idempotency
from shared.errors import InsufficientStorage, Overloaded
from shared.plan_view import plan_view
from shared.queue import cancel_chain, enqueue_chain
from shared.records import PlanRecord, PlanRecords
from shared.schemas.plan import Plan, PlanSpec
from shared.settings import Settings
from shared.store import Store

POLL_AFTER_S = "2"


def _store_and_enqueue(
    spec: PlanSpec, inputs: dict[str, bytes], settings: Settings, records: PlanRecords, store: Store, redis: Redis
) -> PlanRecord:
    """Store the inputs, the record and the job chain; on any failure undo all three."""
    if shortage := store.shortage(store.free_bytes(), settings.store_min_free_mb):
        raise InsufficientStorage(f"{shortage}; nothing was stored")
    try:
        for name, data in inputs.items():
            store.put(spec.id, name, data)
        records.create(spec, artifacts=sorted(inputs))
        enqueue_chain(redis, spec, settings)
    except Exception as exc:
        cancel_chain(redis, spec)
        records.delete(spec)
        store.delete_plan(spec.id)
        if isinstance(exc, InsufficientStorage):
            raise InsufficientStorage(f"{exc.detail}; nothing was stored") from None
        raise Overloaded("the job queue is unavailable; nothing was stored, try again", retry_after=5) from None
    record = records.get(spec.id)
    assert record is not None
    return record


async def accept(
    request: Request,
    response: Response,
    fingerprint: str,
    build: Callable[[], PlanSpec],
    inputs: dict[str, bytes],
    settings: Settings,
    records: PlanRecords,
    store: Store,
    redis: Redis,
    owner: str,
) -> Plan:
    """Create the resource that `build` describes, or return the one an earlier request with the same
    Idempotency-Key created."""
    claim = None
    if (header := request.headers.get("idempotency-key")) is not None:
        claim = await run_in_threadpool(idempotency.claim, redis, owner, header, fingerprint)
        if claim.plan_id is not None and (earlier := records.get(claim.plan_id)) is not None:
            return _accepted(response, earlier)
    try:
        spec = build().model_copy(update={"request_id": request.state.request_id})
        record = await run_in_threadpool(_store_and_enqueue, spec, inputs, settings, records, store, redis)
    except BaseException:  # whatever the error, a 500 included, a retry with the same key must not wait for it
        if claim is not None:
            idempotency.release(redis, claim)
        raise
    if claim is not None:
        idempotency.complete(redis, claim, spec.id)
    return _accepted(response, record)


def _accepted(response: Response, record: PlanRecord) -> Plan:
    response.headers["Location"] = record.spec.path
    response.headers["Retry-After"] = POLL_AFTER_S
    return plan_view(record)
