"""`Idempotency-Key` on POST (IETF draft "The Idempotency-Key HTTP Header Field").

The same key with the same payload returns the same plan, also while the first request is still in flight; the
same key with another payload is a 422. Keys are per API key and remembered for a day.
"""

import hashlib
import time
from dataclasses import dataclass

from redis import Redis

from shared.errors import Conflict, InvalidInput
from shared.records import text

TTL_S = 86400
PENDING_TTL_S = 60
WAIT_S = 30


def fingerprint(*parts: bytes | str) -> str:
    """Digest of a request's meaning (files and parsed fields), not of its bytes: a retry with another multipart
    boundary is the same request."""
    digest = hashlib.sha256()
    for part in parts:
        data = part.encode() if isinstance(part, str) else part
        digest.update(len(data).to_bytes(8, "big") + data)
    return digest.hexdigest()


@dataclass
class Claim:
    key: str
    fingerprint: str
    plan_id: str | None
    """Set when an earlier request with this key already created the plan."""


def claim(redis: Redis, owner: str, header: str, mine: str) -> Claim:
    """Claim `header` for a request whose fingerprint is `mine`."""
    if not 1 <= len(header) <= 255 or not header.isprintable():
        raise InvalidInput("Idempotency-Key must be 1 to 255 printable characters")
    key = f"lvp:idem:{owner}:{hashlib.sha256(header.encode()).hexdigest()}"
    deadline = time.monotonic() + WAIT_S
    while True:
        if redis.set(key, f"pending {mine}", nx=True, ex=PENDING_TTL_S):
            return Claim(key, mine, None)
        value = redis.get(key)
        if value is None:
            continue  # the other request gave up between our two calls: try to claim again
        state, theirs, *plan = text(value).split(" ")
        if theirs != mine:
            raise InvalidInput("this Idempotency-Key was used with a different payload")
        if state == "done":
            return Claim(key, mine, plan[0])
        if time.monotonic() > deadline:
            raise Conflict("a request with this Idempotency-Key is still in flight; retry later", retry_after=5)
        time.sleep(0.05)


def complete(redis: Redis, claim: Claim, plan_id: str) -> None:
    redis.set(claim.key, f"done {claim.fingerprint} {plan_id}", ex=TTL_S)


def release(redis: Redis, claim: Claim) -> None:
    redis.delete(claim.key)
