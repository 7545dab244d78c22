"""`GET /metrics` on a gateway over a real Redis: the Prometheus text format, request counts by route template,
the deployment's state read from Redis, the optional key."""

import time

import httpx
from prometheus_client.parser import text_string_to_metric_families
from redis import Redis

from shared.metrics import count
from shared.queue import queue
from shared.settings import Settings
from tests.conftest import API_KEY, Gateway
from tests.gateway.test_admission import post

Samples = dict[tuple[str, frozenset[tuple[str, str]]], float]


def scrape(url: str, key: str | None = None) -> Samples:
    headers = {"Authorization": f"Bearer {key}"} if key else {}
    response = httpx.get(f"{url}/metrics", headers=headers, timeout=10)
    assert response.status_code == 200, response.text
    assert response.headers["content-type"].startswith("text/plain; version=")
    return {
        (sample.name, frozenset(sample.labels.items())): sample.value
        for family in text_string_to_metric_families(response.text)
        for sample in family.samples
    }


def value(samples: Samples, name: str, **labels: str) -> float:
    return samples.get((name, frozenset(labels.items())), 0.0)


def test_requests_are_counted_by_route_template_and_status(gateway: Gateway) -> None:
    before = scrape(gateway.url)
    plan = post(gateway.url)
    assert plan.status_code == 202
    for _ in range(3):
        assert (
            httpx.get(
                f"{gateway.url}/v1/plans/{plan.json()['id']}", headers={"Authorization": f"Bearer {API_KEY}"}
            ).status_code
            == 200
        )
    assert httpx.get(f"{gateway.url}/v1/plans/pl_nosuchplan").status_code == 401
    assert httpx.head(f"{gateway.url}/healthz").status_code == 200
    assert httpx.get(f"{gateway.url}/no/such/route").status_code == 404
    after = scrape(gateway.url)

    def moved(name: str, **labels: str) -> float:
        return value(after, name, **labels) - value(before, name, **labels)

    assert moved("lvp_http_requests_total", method="POST", route="/v1/plans", status="202") == 1
    assert moved("lvp_http_requests_total", method="GET", route="/v1/plans/{id}", status="200") == 3
    assert moved("lvp_http_requests_total", method="GET", route="/v1/plans/{id}", status="401") == 1
    assert moved("lvp_http_requests_total", method="HEAD", route="/healthz", status="200") == 1
    assert moved("lvp_http_requests_total", method="GET", route="unmatched", status="404") == 1
    assert moved("lvp_http_request_duration_seconds_count", method="GET", route="/v1/plans/{id}") == 4
    assert value(after, "lvp_http_request_duration_seconds_sum", method="POST", route="/v1/plans") > 0
    # No series per path: the plan's id appears in no label.
    assert not any(plan.json()["id"] in dict(labels).get("route", "") for _, labels in after)


def test_plans_queues_and_workers_come_from_redis(gateway: Gateway, redis: Redis) -> None:
    first, second = post(gateway.url, "pick up the cup"), post(gateway.url, "open the drawer")
    assert first.status_code == second.status_code == 202
    time.sleep(1.1)  # the oldest queued job's age is measured in whole RQ timestamps
    samples = scrape(gateway.url)
    assert value(samples, "lvp_plans", kind="plan", status="queued") == 2
    assert value(samples, "lvp_plans", kind="plan", status="succeeded") == 0
    assert value(samples, "lvp_plans", kind="extraction", status="queued") == 0
    # Each plan's first job waits on the planner queue; the later ones wait on their dependencies, not queued.
    assert value(samples, "lvp_queue_depth", queue="planner") == len(queue("planner", redis)) == 2
    assert value(samples, "lvp_queue_depth", queue="extractor") == 0
    assert 1.0 <= value(samples, "lvp_queue_oldest_age_seconds", queue="planner") < 60
    assert value(samples, "lvp_queue_oldest_age_seconds", queue="executor") == 0
    assert value(samples, "lvp_workers", queue="planner") == 0


def test_event_counters_written_by_workers_are_exposed(gateway: Gateway, redis: Redis) -> None:
    count(redis, "lvp_job_retries", queue="planner")
    count(redis, "lvp_job_retries", queue="planner")
    count(redis, "lvp_job_time_limit", queue="extractor")
    count(redis, "lvp_webhook_attempts", outcome="failed")
    samples = scrape(gateway.url)
    assert value(samples, "lvp_job_retries_total", queue="planner") == 2
    assert value(samples, "lvp_job_time_limit_total", queue="extractor") == 1
    assert value(samples, "lvp_job_worker_lost_total", queue="planner") == 0
    assert value(samples, "lvp_webhook_attempts_total", outcome="failed") == 1


def test_metrics_key_is_required_when_set(settings: Settings) -> None:
    with Gateway(settings.model_copy(update={"metrics_key": "scrape-secret"})) as gateway:
        for headers in ({}, {"Authorization": f"Bearer {API_KEY}"}, {"Authorization": "Bearer wrong"}):
            refused = httpx.get(f"{gateway.url}/metrics", headers=headers)
            assert refused.status_code == 401
            assert refused.headers["content-type"] == "application/problem+json"
            assert refused.headers["www-authenticate"] == "Bearer"
        assert value(scrape(gateway.url, key="scrape-secret"), "lvp_workers", queue="planner") == 0


def test_metrics_without_a_key_set_need_no_authorization(gateway: Gateway) -> None:
    assert ("lvp_workers", frozenset({("queue", "executor")})) in scrape(gateway.url)
