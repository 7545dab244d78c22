"""Webhook signatures per the Standard Webhooks specification (https://www.standardwebhooks.com, symmetric "v1").

A message carries three headers: `webhook-id` (the same on every retry of one message), `webhook-timestamp` (unix
seconds of the attempt) and `webhook-signature`, a space-separated list of `v1,<base64 HMAC-SHA256>` of
`<id>.<timestamp>.<body>` under the secret's key. A secret is `whsec_` + the base64 of 32 random bytes.

`verify` is what a receiver runs; the README shows it, and the tests check both against the specification's
published test vectors.
"""

import base64
import binascii
import hashlib
import hmac
import secrets
import time
from collections.abc import Mapping

PREFIX = "whsec_"
SECRET_BYTES = 32
TOLERANCE_S = 300
"""A receiver refuses a message whose timestamp is further than this from its clock, seconds (the spec's 5 min)."""


class WebhookVerificationError(Exception):
    """A message that does not verify: headers missing, timestamp out of tolerance, or no signature matches."""


def new_secret() -> str:
    return PREFIX + base64.b64encode(secrets.token_bytes(SECRET_BYTES)).decode()


def _key(secret: str) -> bytes:
    encoded = secret.removeprefix(PREFIX)
    try:
        # Some libraries hand out secrets without base64 padding; add what is missing.
        key = base64.b64decode(encoded + "=" * (-len(encoded) % 4), validate=True)
    except (binascii.Error, ValueError):
        raise ValueError("a webhook secret is whsec_ followed by base64") from None
    if not key:
        raise ValueError("the webhook secret is empty")
    return key


def sign(secret: str, msg_id: str, timestamp: int, body: bytes) -> str:
    """The `webhook-signature` header value of one message."""
    digest = hmac.new(_key(secret), f"{msg_id}.{timestamp}.".encode() + body, hashlib.sha256).digest()
    return "v1," + base64.b64encode(digest).decode()


def headers(secret: str, msg_id: str, body: bytes, timestamp: int | None = None) -> dict[str, str]:
    """The three signature headers of one delivery attempt (timestamp: now)."""
    ts = int(time.time()) if timestamp is None else timestamp
    return {"webhook-id": msg_id, "webhook-timestamp": str(ts), "webhook-signature": sign(secret, msg_id, ts, body)}


def verify(secret: str, message_headers: Mapping[str, str], body: bytes, now: float | None = None) -> None:
    """Raise WebhookVerificationError unless the message's headers (names lower case) sign `body` under `secret`,
    with a timestamp within TOLERANCE_S of `now` (default: the clock)."""
    try:
        msg_id = message_headers["webhook-id"]
        timestamp = int(message_headers["webhook-timestamp"])
        signatures = message_headers["webhook-signature"].split()
    except (KeyError, ValueError):
        raise WebhookVerificationError(
            "webhook-id, webhook-timestamp or webhook-signature missing or malformed"
        ) from None
    if abs((time.time() if now is None else now) - timestamp) > TOLERANCE_S:
        raise WebhookVerificationError(f"timestamp {timestamp} is more than {TOLERANCE_S} s from now")
    expected = sign(secret, msg_id, timestamp, body)
    if not any(hmac.compare_digest(expected, given) for given in signatures if given.startswith("v1,")):
        raise WebhookVerificationError("no v1 signature matches")
