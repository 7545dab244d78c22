"""The gateway's Redis clients: bounded pools that make a burst of requests wait for a connection instead of
failing, and timeouts short enough that every request answers within 2 s when Redis is down or hung.

Workers retry Redis for about a minute (`shared.queue.connect`), to ride out a restart; a request must not wait
that long: its client retries a refused connection once, then the request answers 503 with Retry-After.
"""

from typing import Any

from redis import BlockingConnectionPool, Redis
from redis.asyncio import BlockingConnectionPool as AsyncBlockingConnectionPool
from redis.asyncio import Redis as AsyncRedis
from redis.asyncio.retry import Retry as AsyncRetry
from redis.backoff import ExponentialBackoff
from redis.exceptions import ConnectionError
from redis.retry import Retry

from shared.settings import Settings

CONNECT_TIMEOUT_S = 1.0
COMMAND_TIMEOUT_S = 1.0
"""Longest wait for a connection or a reply. The gateway's commands take milliseconds, so a Redis silent for this
long is hung; the margin is for an event loop busy with hundreds of requests, whose waits count here too. The
second left of the 2 s is for the request's own work on a busy machine: at 1.5 s, a hung Redis's answer on the
execution route once took 2.0 s in CI."""
POOL_WAIT_S = 10.0
"""Longest a request waits for a pooled connection while all are busy (load: latency, not errors)."""
HEALTH_CHECK_S = 30
RETRIES = 1
"""Retries of a refused or dropped connection (never of a timeout): one, so that a pooled connection that Redis
closed since its last use is replaced without an error."""


def _url(settings: Settings) -> str:
    if not settings.redis_url:
        raise RuntimeError("LVP_REDIS_URL is not set (`lvp serve` sets it to an embedded Redis)")
    return settings.redis_url


def _pool_options(settings: Settings, command_timeout_s: float) -> dict[str, Any]:
    return {
        "max_connections": settings.redis_pool_size,
        "timeout": POOL_WAIT_S,
        "socket_connect_timeout": CONNECT_TIMEOUT_S,
        "socket_timeout": command_timeout_s,
        "health_check_interval": HEALTH_CHECK_S,
    }


def connect_gateway(settings: Settings, command_timeout_s: float = COMMAND_TIMEOUT_S) -> Redis:
    """The blocking client of the routes that run in the thread pool (submissions, lists, cancel, readiness).
    `command_timeout_s` is longer only for a client that waits on blocking reads (executor answers)."""
    retry = Retry(ExponentialBackoff(cap=0.2, base=0.05), retries=RETRIES, supported_errors=(ConnectionError,))
    pool = BlockingConnectionPool.from_url(_url(settings), retry=retry, **_pool_options(settings, command_timeout_s))
    return Redis(connection_pool=pool)


def connect_gateway_async(settings: Settings) -> AsyncRedis:
    """The event loop's client: status reads, event streams and the record cache's update subscription."""
    retry = AsyncRetry(ExponentialBackoff(cap=0.2, base=0.05), retries=RETRIES, supported_errors=(ConnectionError,))
    pool = AsyncBlockingConnectionPool.from_url(
        _url(settings), retry=retry, **_pool_options(settings, COMMAND_TIMEOUT_S)
    )
    return AsyncRedis(connection_pool=pool)
