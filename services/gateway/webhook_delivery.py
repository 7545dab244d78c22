"""Sending one webhook message (a shared.webhooks.Delivery): check the target, sign, POST, count the attempt.

An attempt succeeds on a 2xx answer. Anything else fails it, and RQ retries it on its schedule: a 3xx among them,
since a redirect is never followed (it could lead anywhere, a private address included). A target that now
resolves to a refused address is not retried.

The request goes to the address the check resolved (the TLS handshake still checks the certificate against the
URL's host name), so no second name lookup can point it elsewhere.
"""

import http.client
import logging
import socket
import ssl
from urllib.parse import urlsplit

from redis import Redis
from rq import get_current_job

from shared.context import WorkerContext
from shared.settings import Settings
from shared.webhook_signing import headers
from shared.webhook_targets import Target, UnsafeWebhookTarget, resolve
from shared.webhooks import Delivery, count_attempt, secret_for

log = logging.getLogger("lvp.webhooks")
USER_AGENT = "lvp-webhooks/1"
MAX_REASON_CHARS = 200


class DeliveryFailed(Exception):
    """One attempt that got no 2xx answer; RQ retries the job."""


class _PinnedHTTP(http.client.HTTPConnection):
    def __init__(self, target: Target, timeout: float) -> None:
        super().__init__(target.url.hostname or "", target.port, timeout=timeout)
        self.address = target.address

    def connect(self) -> None:
        self.sock = socket.create_connection((self.address, self.port), self.timeout)


class _PinnedHTTPS(http.client.HTTPSConnection):
    def __init__(self, target: Target, timeout: float) -> None:
        self.tls = ssl.create_default_context()
        super().__init__(target.url.hostname or "", target.port, timeout=timeout, context=self.tls)
        self.address = target.address

    def connect(self) -> None:
        self.sock = self.tls.wrap_socket(
            socket.create_connection((self.address, self.port), self.timeout), server_hostname=self.host
        )


def post(target: Target, body: bytes, extra: dict[str, str], timeout_s: float) -> tuple[int, str]:
    """POST `body` to `target` with the `extra` headers; the answer's status and a short reason (its Location for
    a redirect)."""
    connection = (_PinnedHTTPS if target.url.scheme == "https" else _PinnedHTTP)(target, timeout_s)
    try:
        connection.request(
            "POST",
            target.path,
            body=body,
            headers={"Content-Type": "application/json", "User-Agent": USER_AGENT, **extra},
        )
        answer = connection.getresponse()
        reason = answer.getheader("location", "") if 300 <= answer.status < 400 else answer.reason
        answer.read(64 * 1024)
        return answer.status, reason[:MAX_REASON_CHARS]
    finally:
        connection.close()


def _attempt() -> tuple[int, int]:
    """This attempt's number and the most there will be, from the running RQ job."""
    job = get_current_job()
    if job is None or job.retry_intervals is None:
        return 1, 1
    total = len(job.retry_intervals) + 1
    return total - (job.retries_left or 0), total


def send(delivery: Delivery, redis: Redis, settings: Settings) -> str:
    """One attempt at `delivery`: 'delivered' or 'refused'; DeliveryFailed for RQ to retry."""
    attempt, attempts = _attempt()
    # The origin only: a webhook URL's path or query often holds a token of its own.
    parts = urlsplit(delivery.url)
    where = (
        f"webhook {delivery.id} ({delivery.event}) to {parts.scheme}://{parts.netloc}, attempt {attempt} of {attempts}"
    )
    try:
        target = resolve(delivery.url, settings.webhook_allow_private)
    except UnsafeWebhookTarget as refused:
        count_attempt(redis, "refused")
        log.warning("%s: refused, not retried: %s", where, refused.detail)
        return "refused"
    body = delivery.body.encode()
    try:
        signed = headers(secret_for(redis, delivery.owner), delivery.id, body)
        event = {"LVP-Event": delivery.event, **({"LVP-Stage": delivery.stage} if delivery.stage else {})}
        status, reason = post(target, body, {**signed, **event}, settings.webhook_timeout_s)
    except (OSError, http.client.HTTPException) as exc:
        status, reason = 0, f"{type(exc).__name__}: {exc}"
    if 200 <= status < 300:
        count_attempt(redis, "delivered")
        log.info("%s: delivered (%d)", where, status)
        return "delivered"
    count_attempt(redis, "failed")
    outcome = (
        f"redirect to {reason!r} not followed" if 300 <= status < 400 else (f"{status} {reason}" if status else reason)
    )
    log.warning("%s: failed: %s%s", where, outcome, "" if attempt < attempts else "; giving up")
    raise DeliveryFailed(f"{where}: {outcome}")


def deliver(worker: WorkerContext[None], delivery: dict[str, object]) -> dict[str, str]:
    """The RQ job: one attempt at a shared.webhooks.Delivery (as JSON)."""
    message = Delivery.model_validate(delivery)
    return {"id": message.id, "status": send(message, worker.redis, worker.settings)}
