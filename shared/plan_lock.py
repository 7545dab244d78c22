"""A plan's lock in Redis, for stores that workers on several hosts share (shared.s3_store).

The lock serialises what `Store.lock` protects (shared.store): an attempt's check that it is the job's latest, its
artifact write, the manifest's rewrite and the record's artifact list, against a newer attempt starting, another
job of the plan rewriting the manifest, or the plan ending. A flock does that on one host's folder; across hosts
only something every party reaches does, and every worker and the gateway reach Redis.

Its key expires by itself should its holder die (as a flock is released), after its TTL (`LVP_S3_LOCK_TTL_S`);
while the holder lives a thread extends it every third of that, so a slow upload (a large multipart video) keeps
it as long as it takes.
"""

import threading
from collections.abc import Iterator
from contextlib import contextmanager

from redis import Redis
from redis.lock import Lock


def lock_key(plan_id: str) -> str:
    return f"lvp:plan:{plan_id}:lock"


@contextmanager
def plan_lock(redis: Redis, plan_id: str, ttl_s: float) -> Iterator[None]:
    """Hold plan `plan_id`'s lock for the block, waiting as long as another holder keeps it."""
    # Not thread-local: the keeper thread extends the token its holder took.
    lock = redis.lock(lock_key(plan_id), timeout=ttl_s, sleep=0.01, thread_local=False)
    lock.acquire()
    done = threading.Event()
    keeper = threading.Thread(target=_keep, args=(lock, done, ttl_s / 3), daemon=True)
    keeper.start()
    try:
        yield
    finally:
        done.set()
        keeper.join()
        lock.release()


def _keep(lock: Lock, done: threading.Event, every_s: float) -> None:
    while not done.wait(every_s):
        lock.reacquire()
