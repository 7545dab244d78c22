"""Server-sent events of a plan's (or an extraction's) status: its status document each time it changes.

A stream reads the same record cache as the status route: a write's update message wakes it at once, and it reads
again every MAX_AGE_S regardless, so that a lost message leaves it no staler than a poll. The first event is the
current status, so a client that reconnects has missed nothing. The stream ends once the plan is terminal and no
job of it is still running (a canceled plan's running job writes its own end a frame or a step later), or
SETTLE_S after it turned terminal, should that job's worker be gone. A comment every KEEPALIVE_S, Redis outages
included, keeps clients and proxies from closing a quiet stream.
"""

import asyncio
import logging
import time
from collections.abc import AsyncIterator
from contextlib import suppress

from fastapi import Request
from redis.exceptions import RedisError

from services.gateway.record_cache import MAX_AGE_S, RecordCache
from shared.records import PlanRecord
from shared.schemas.plan import TERMINAL

log = logging.getLogger("lvp.gateway")

MEDIA_TYPE = "text/event-stream"
KEEPALIVE_S = 15.0
SETTLE_S = 10.0
RETRY_MS = 2000
"""How long a client waits before reconnecting after the stream broke (the SSE `retry` field)."""
HEADERS = {"Cache-Control": "no-cache", "X-Accel-Buffering": "no"}


def status_event(document: bytes) -> bytes:
    """One `status` event; a status document is one line of JSON, so it is one `data` line."""
    return b"event: status\ndata: " + document + b"\n\n"


def _settled(record: PlanRecord, terminal_since: float) -> bool:
    running = any(job.status == "running" for job in record.jobs.values())
    return not running or time.monotonic() - terminal_since >= SETTLE_S


async def stream_status(request: Request, cache: RecordCache, plan_id: str) -> AsyncIterator[bytes]:
    """The stream's bytes for a plan the caller may read (checked before the stream starts). It ends when the plan
    has settled (see the module), when it is deleted (retention), or when the client goes away."""
    yield f"retry: {RETRY_MS}\n\n".encode()
    sent: bytes | None = None
    quiet_since = time.monotonic()
    terminal_since: float | None = None
    redis_down = False
    with cache.watch(plan_id) as updated:
        while not await request.is_disconnected():
            if time.monotonic() - quiet_since >= KEEPALIVE_S:
                yield b": keep-alive\n\n"
                quiet_since = time.monotonic()
            updated.clear()
            try:
                record = await cache.get(plan_id)
            except (RedisError, OSError):
                if not redis_down:
                    log.warning("status stream of %s: Redis unavailable, retrying every %.0f s", plan_id, MAX_AGE_S)
                redis_down = True
                await asyncio.sleep(MAX_AGE_S)
                continue
            redis_down = False
            if record is None:
                return
            document = cache.document(record)
            if document != sent:
                yield status_event(document)
                sent, quiet_since = document, time.monotonic()
            if record.status in TERMINAL:
                terminal_since = terminal_since or time.monotonic()
                if _settled(record, terminal_since):
                    return
            with suppress(TimeoutError):
                await asyncio.wait_for(updated.wait(), MAX_AGE_S)
