"""Who may submit now: a per-key rate limit (429) and backpressure on the planner queue's depth (503).
Both answer with Retry-After and are checked before the body is read."""

import time

from redis import Redis

from shared.errors import Overloaded, TooManyRequests
from shared.settings import Settings

WINDOW_S = 60


def admit(redis: Redis, settings: Settings, owner: str) -> None:
    depth = redis.llen("rq:queue:planner")
    if depth >= settings.max_queue_depth:
        raise Overloaded(
            f"{depth} planner jobs are queued (limit {settings.max_queue_depth}); try again later", retry_after=30
        )
    window = int(time.time() // WINDOW_S)
    key = f"lvp:rate:{owner}:{window}"
    pipe = redis.pipeline()
    pipe.incr(key)
    pipe.expire(key, WINDOW_S * 2)
    count, _ = pipe.execute()
    if count > settings.rate_limit_per_minute:
        retry_after = int((window + 1) * WINDOW_S - time.time()) + 1
        raise TooManyRequests(
            f"more than {settings.rate_limit_per_minute} submissions in a minute with this key", retry_after=retry_after
        )
