"""The gateway's cache of plan records for the status route, which clients poll.

Every write of a record publishes its key on `shared.records.UPDATES` in the same atomic step as the write; a
listener task drops the cached record when it hears of it, so a poll after a write sees the write as soon as its
message has arrived (well under a millisecond on one host). Two bounds keep that true when messages are lost:
an entry is served for at most MAX_AGE_S, and nothing is served while the subscription is down (a Redis restart)
or from before it was last (re)established.

The same messages wake the status event streams (services.gateway.events) that `watch` a plan.
"""

import asyncio
import logging
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from redis.asyncio import Redis as AsyncRedis
from redis.exceptions import RedisError

from shared.records import UPDATES, PlanRecord, PlanRecords, plan_key

log = logging.getLogger("lvp.gateway")

MAX_AGE_S = 1.0
"""Longest a cached record is served: the staleness bound should an update message be lost."""
MAX_ENTRIES = 10_000
RESUBSCRIBE_S = 0.5


@dataclass
class _Entry:
    fetched: float  # monotonic time the read that produced it started
    record: PlanRecord
    document: bytes | None = None  # the record's status document, rendered on first use


class RecordCache:
    def __init__(self, redis: AsyncRedis, render: Callable[[PlanRecord], bytes]) -> None:
        self.redis = redis
        self.render = render
        self._entries: OrderedDict[str, _Entry] = OrderedDict()
        self._invalidated: dict[str, float] = {}  # key -> when its last update message arrived (monotonic)
        self._live_since: float | None = None  # when the current subscription started; None while down
        self._watchers: dict[str, set[asyncio.Event]] = {}

    @property
    def live(self) -> bool:
        """Whether the update subscription is up (while it is down, nothing is served from the cache)."""
        return self._live_since is not None

    async def get(self, plan_id: str) -> PlanRecord | None:
        """The record, from the cache when it is fresh, else from Redis (a missing plan is never cached)."""
        key = plan_key(plan_id)
        started = time.monotonic()
        entry = self._entries.get(key)
        if entry is not None and self._servable(entry.fetched, started):
            self._entries.move_to_end(key)
            return entry.record
        record = PlanRecords.parse(await self.redis.hgetall(key))
        # Store only what no update message has overtaken: one that arrived while the read was in flight means
        # the record may already be older than Redis's.
        if record is not None and self._live_since is not None and self._invalidated.get(key, -1.0) < started:
            self._entries[key] = _Entry(started, record)
            self._entries.move_to_end(key)
            if len(self._entries) > MAX_ENTRIES:
                self._entries.popitem(last=False)
        return record

    def document(self, record: PlanRecord) -> bytes:
        """`render(record)`, computed once per cached record: a status document depends on the record alone."""
        entry = self._entries.get(plan_key(record.spec.id))
        if entry is None or entry.record is not record:
            return self.render(record)
        if entry.document is None:
            entry.document = self.render(record)
        return entry.document

    @contextmanager
    def watch(self, plan_id: str) -> Iterator[asyncio.Event]:
        """An event that the plan's update messages set, for as long as the block runs. Clear it before reading the
        record, so that a write during the read still wakes the next wait."""
        key = plan_key(plan_id)
        updated = asyncio.Event()
        self._watchers.setdefault(key, set()).add(updated)
        try:
            yield updated
        finally:
            watchers = self._watchers[key]
            watchers.discard(updated)
            if not watchers:
                del self._watchers[key]

    def _servable(self, fetched: float, now: float) -> bool:
        return self._live_since is not None and fetched >= self._live_since and now - fetched < MAX_AGE_S

    def _drop(self, key: str) -> None:
        now = time.monotonic()
        self._entries.pop(key, None)
        self._invalidated[key] = now
        for updated in self._watchers.get(key, ()):
            updated.set()
        if len(self._invalidated) > MAX_ENTRIES:
            # Marks older than MAX_AGE_S guard no entry that could still be served.
            self._invalidated = {k: t for k, t in self._invalidated.items() if now - t < MAX_AGE_S}

    async def listen(self) -> None:
        """Follow UPDATES until cancelled, resubscribing after any Redis error (the cache is off meanwhile)."""
        while True:
            pubsub = self.redis.pubsub()
            try:
                await pubsub.subscribe(UPDATES)
                while True:
                    message = await pubsub.get_message(timeout=1.0)
                    if message is None:
                        continue
                    if message["type"] == "subscribe":  # from here on, Redis sends us every update
                        self._live_since = time.monotonic()
                    elif message["type"] == "message":
                        self._drop(message["data"].decode())
            except (RedisError, OSError):
                log.warning("plan update subscription lost; status reads go to Redis until it is back")
            finally:
                self._live_since = None
                self._entries.clear()
                await pubsub.aclose()
            await asyncio.sleep(RESUBSCRIBE_S)
