"""Webhook delivery by the real worker process (python -m services.gateway.webhook_worker, RQ's scheduler
included) to a real receiver on 127.0.0.1: signed messages, retries with backoff, redirects not followed, the
target checked again before each attempt, each attempt counted."""

import json
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from redis import Redis
from rq import Worker

from shared.queue import WEBHOOK_QUEUE, queue
from shared.records import PlanRecords
from shared.schemas.plan import PlanSpec
from shared.settings import Settings
from shared.webhook_signing import verify
from shared.webhooks import attempt_counts, notify, secret_for
from tests.conftest import API_KEY, Gateway
from tests.gateway.test_plan_validation import TEXT, image, post
from tests.webhook_receiver import Receiver

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def receiver() -> Iterator[Receiver]:
    running = Receiver()
    yield running
    running.close()


def start_worker(settings: Settings, allow_private: bool, **extra_env: str) -> subprocess.Popen:
    env = {
        **extra_env,
        "PATH": "/usr/bin:/bin",
        "PYTHONPATH": str(ROOT),
        "LVP_REDIS_URL": settings.redis_url or "",
        "LVP_STORE": settings.store,
        "LVP_WEBHOOK_ALLOW_PRIVATE": str(allow_private).lower(),
        "LVP_WEBHOOK_BACKOFF_S": "1",
        "LVP_WEBHOOK_RETRY_WINDOW_S": "3",
    }
    process = subprocess.Popen([sys.executable, "-m", "services.gateway.webhook_worker"], cwd=ROOT, env=env)
    with Redis.from_url(env["LVP_REDIS_URL"]) as redis:
        deadline = time.monotonic() + 30
        while not Worker.count(queue=queue(WEBHOOK_QUEUE, redis)):
            assert process.poll() is None and time.monotonic() < deadline, "the webhook worker did not start"
            time.sleep(0.1)
    return process


def stop(process: subprocess.Popen) -> None:
    """SIGTERM, then SIGKILL after 5 s: RQ's worker may wait up to a minute for its pub/sub thread at shutdown
    (redis-py's PubSubWorkerThread, which waits 60 s for a subscription once unsubscribed)."""
    process.terminate()
    try:
        process.wait(5)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


@pytest.fixture
def worker(redis: Redis, settings: Settings) -> Iterator[subprocess.Popen]:
    process = start_worker(settings, allow_private=True)
    yield process
    stop(process)


@pytest.fixture
def fast_settings(settings: Settings) -> Settings:
    """The worker's backoff (1 s, 2 s: three attempts in 3 s), for the deliveries the test enqueues itself."""
    return settings.model_copy(
        update={"webhook_allow_private": True, "webhook_backoff_s": 1, "webhook_retry_window_s": 3}
    )


def plan_with_webhook(settings: Settings, url: str) -> PlanSpec:
    """A queued plan whose webhook is `url`, submitted through the gateway (no plan workers run here)."""
    with (
        Gateway(settings) as gateway,
        httpx.Client(base_url=gateway.url, headers={"Authorization": f"Bearer {API_KEY}"}) as api,
    ):
        response = post(api, image(), [*TEXT, ("webhook", url), ("webhook_events", "start,completed")])
        assert response.status_code == 202, response.text
        record = PlanRecords(Redis.from_url(settings.redis_url or "")).get(response.json()["id"])
    assert record is not None
    return record.spec


def test_a_delivery_is_signed_with_the_owners_secret(
    redis: Redis, fast_settings: Settings, worker: subprocess.Popen, receiver: Receiver
) -> None:
    spec = plan_with_webhook(fast_settings, receiver.url("/hook"))
    notify(redis, fast_settings, spec, started=True)
    notify(redis, fast_settings, spec, started=True)  # once per plan and event
    notify(redis, fast_settings, spec, spec.jobs[0])  # neither a stage's end (not subscribed anyway) nor the end
    receiver.wait(lambda: len(receiver.received) == 1)
    time.sleep(1.5)
    [message] = receiver.received
    verify(secret_for(redis, spec.owner), message.headers, message.body)
    assert message.headers["webhook-id"] == f"msg_{spec.id}_start"
    assert message.headers["lvp-event"] == "start"
    assert message.headers["content-type"] == "application/json"
    document = json.loads(message.body)
    assert document["id"] == spec.id and document["schema"] == "lvp.plan/v1" and document["status"] == "queued"
    assert attempt_counts(redis) == {"delivered": 1}


def test_a_receiver_that_fails_twice_gets_the_third_attempt(
    redis: Redis, fast_settings: Settings, worker: subprocess.Popen, receiver: Receiver
) -> None:
    receiver.answers["/flaky"] = [500, 503, 200]
    spec = plan_with_webhook(fast_settings, receiver.url("/flaky"))
    PlanRecords(redis).set_state(spec.id, "failed", "planning")
    notify(redis, fast_settings, spec)
    receiver.wait(lambda: len(receiver.on("/flaky")) == 3, timeout_s=30)
    attempts = receiver.on("/flaky")
    assert {a.headers["webhook-id"] for a in attempts} == {f"msg_{spec.id}_completed"}  # one message, three tries
    assert len({a.body for a in attempts}) == 1
    # RQ's scheduler keeps whole seconds, so each wait may come up to 1 s early: 1 s, then 2 s, backoff.
    assert attempts[2].at - attempts[1].at >= 1.0, [a.at for a in attempts]
    assert attempts[2].at - attempts[0].at >= 1.5, [a.at for a in attempts]
    for attempt in attempts:
        verify(secret_for(redis, spec.owner), attempt.headers, attempt.body)
    deadline = time.monotonic() + 10
    while attempt_counts(redis) != {"failed": 2, "delivered": 1}:
        assert time.monotonic() < deadline, attempt_counts(redis)
        time.sleep(0.1)


def test_a_redirect_is_not_followed_and_counts_as_a_failed_attempt(
    redis: Redis, fast_settings: Settings, worker: subprocess.Popen, receiver: Receiver
) -> None:
    receiver.answers["/moved"] = [302, 307, 204]
    spec = plan_with_webhook(fast_settings, receiver.url("/moved"))
    notify(redis, fast_settings, spec, started=True)
    receiver.wait(lambda: len(receiver.on("/moved")) == 3, timeout_s=30)
    time.sleep(1)
    assert receiver.on("/elsewhere") == []
    assert attempt_counts(redis) == {"failed": 2, "delivered": 1}


def test_a_receiver_that_never_answers_2xx_is_given_up_after_the_window(
    redis: Redis, fast_settings: Settings, worker: subprocess.Popen, receiver: Receiver
) -> None:
    receiver.answers["/down"] = [500]
    spec = plan_with_webhook(fast_settings, receiver.url("/down"))
    notify(redis, fast_settings, spec, started=True)
    receiver.wait(lambda: len(receiver.on("/down")) == 3, timeout_s=30)
    time.sleep(4)  # past the window: no fourth attempt
    assert len(receiver.on("/down")) == 3
    assert attempt_counts(redis) == {"failed": 3}


def test_the_worker_checks_the_target_again_before_sending(
    redis: Redis, settings: Settings, fast_settings: Settings, receiver: Receiver
) -> None:
    """A target accepted at submission (here: private ranges were allowed then) is refused at delivery when the
    worker's check says no, and not retried."""
    strict = start_worker(settings, allow_private=False)
    try:
        spec = plan_with_webhook(fast_settings, receiver.url("/hook"))
        notify(redis, fast_settings, spec, started=True)
        deadline = time.monotonic() + 20
        while attempt_counts(redis) != {"refused": 1}:
            assert time.monotonic() < deadline, attempt_counts(redis)
            time.sleep(0.1)
        time.sleep(2)
        assert receiver.received == [] and attempt_counts(redis) == {"refused": 1}
    finally:
        stop(strict)


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command to make a certificate")
def test_https_deliveries_verify_the_receivers_certificate(
    redis: Redis, settings: Settings, fast_settings: Settings, tmp_path: Path
) -> None:
    """Connected to the checked address, the TLS handshake still verifies the certificate for the URL's host: a
    worker that trusts the receiver's certificate (SSL_CERT_FILE) delivers, one that does not fails the attempt."""
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(
        [
            "openssl",
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-days",
            "1",
            "-subj",
            "/CN=127.0.0.1",
            "-addext",
            "subjectAltName=IP:127.0.0.1",
            "-keyout",
            str(key),
            "-out",
            str(cert),
        ],
        check=True,
        capture_output=True,
    )
    receiver = Receiver(tls=(str(cert), str(key)))
    try:
        spec = plan_with_webhook(fast_settings, receiver.url("/tls"))
        trusting = start_worker(settings, allow_private=True, SSL_CERT_FILE=str(cert))
        try:
            notify(redis, fast_settings, spec, started=True)
            receiver.wait(lambda: len(receiver.received) == 1, timeout_s=20)
        finally:
            stop(trusting)
        verify(secret_for(redis, spec.owner), receiver.received[0].headers, receiver.received[0].body)
        untrusting = start_worker(settings, allow_private=True)
        try:
            PlanRecords(redis).set_state(spec.id, "failed", "planning")
            notify(redis, fast_settings, spec)
            deadline = time.monotonic() + 20
            while attempt_counts(redis).get("failed", 0) < 3:
                assert time.monotonic() < deadline, attempt_counts(redis)
                time.sleep(0.1)
        finally:
            stop(untrusting)
        assert len(receiver.received) == 1 and attempt_counts(redis) == {"delivered": 1, "failed": 3}
    finally:
        receiver.close()
