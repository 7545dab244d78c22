"""Webhook delivery worker: `python -m services.gateway.webhook_worker` serves the `webhooks` queue.

Its own process, started beside the others by `lvp serve` and docker-compose, rather than a second queue of an
existing worker: a delivery waits up to LVP_WEBHOOK_TIMEOUT_S on a slow receiver and must not wait behind a
planner stage or an extraction (nor hold one up); and the retries' backoff needs RQ's scheduler, which RQ runs in
a forked child of the worker, something a planner with a CUDA context or an extractor with MediaPipe loaded must
not do. This process loads nothing but the shared package. It belongs to the gateway, which owns the webhook
contract (the fields, the secrets), yet it is a worker: nothing is sent on the gateway's request path.
"""

from shared.queue import WEBHOOK_QUEUE
from shared.settings import Settings
from shared.worker import run_worker


def setup(settings: Settings) -> None:
    """Nothing to load: the context's settings and Redis are all a delivery needs."""


if __name__ == "__main__":
    run_worker(WEBHOOK_QUEUE, setup, with_scheduler=True)
