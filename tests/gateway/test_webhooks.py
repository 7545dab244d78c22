"""The gateway's side of webhooks: the fields on POST, the target check at submission, the per-key secret, and the
completed event of a canceled plan (enqueued, never sent, on the request path). No workers run here."""

import base64
import json
from collections.abc import Iterator

import httpx
import pytest
from redis import Redis
from rq.job import Job
from rq.serializers import JSONSerializer

from shared.plan_view import plan_json
from shared.queue import WEBHOOK_QUEUE
from shared.records import PlanRecords
from shared.settings import Settings
from shared.webhooks import Delivery
from tests.conftest import API_KEY, OTHER_KEY, Gateway
from tests.gateway.test_plan_validation import TEXT, assert_nothing_happened, image, post
from tests.images import scene

REFUSED = {
    "loopback": "http://127.0.0.1:9/hook",
    "loopback v6": "http://[::1]/hook",
    "private 10/8": "https://10.1.2.3/hook",
    "private 192.168/16": "http://192.168.0.10:8080/",
    "link-local (cloud metadata)": "http://169.254.169.254/latest/meta-data",
    "unspecified": "http://0.0.0.0/",
    "multicast": "http://224.0.0.1/",
    "reserved": "http://240.0.0.1/",
    "IPv4-mapped loopback": "http://[::ffff:127.0.0.1]/",
    "localhost by name": "http://localhost:8000/hook",
}
MALFORMED = {
    "ftp scheme": ("ftp://example.com/hook", "http or https"),
    "no host": ("http:///hook", "must name a host"),
    "credentials": ("https://user:pw@example.com/", "credentials"),
    "bad port": ("https://example.com:99999/", "invalid port"),
    "not a URL": ("hook me", "http or https"),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_a_private_range_webhook_is_refused_with_422(
    api: httpx.Client, redis: Redis, settings: Settings, case: str
) -> None:
    response = post(api, image(), [*TEXT, ("webhook", REFUSED[case])])
    assert response.status_code == 422, response.text
    problem = response.json()
    assert response.headers["content-type"].startswith("application/problem+json")
    assert problem["errors"][0]["field"] == "webhook"
    assert "LVP_WEBHOOK_ALLOW_PRIVATE" in problem["errors"][0]["message"]
    assert_nothing_happened(redis, settings)


def test_json_plans_and_extractions_check_the_webhook_too(api: httpx.Client, redis: Redis, settings: Settings) -> None:
    body = {
        "image": "data:image/jpeg;base64," + base64.b64encode(scene()).decode(),
        "instruction": "pick up the cup",
        "webhook": "http://10.0.0.1/hook",
    }
    assert api.post("/v1/plans", json=body).json()["errors"][0]["field"] == "webhook"
    video = [("video", ("a.mp4", b"\0\0\0\x18ftypisom" + b"\0" * 64, "video/mp4"))]
    response = api.post("/v1/extractions", files=[*video, ("webhook", (None, "http://192.168.1.1/"))])
    assert response.status_code == 422 and response.json()["errors"][0]["field"] == "webhook", response.text
    assert_nothing_happened(redis, settings)


@pytest.mark.parametrize("case", list(MALFORMED))
def test_a_malformed_webhook_url_is_422(api: httpx.Client, redis: Redis, settings: Settings, case: str) -> None:
    url, message = MALFORMED[case]
    response = post(api, image(), [*TEXT, ("webhook", url)])
    assert response.status_code == 422, response.text
    assert message in response.text
    assert_nothing_happened(redis, settings)


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ([("webhook_events", "completed")], "needs a webhook URL"),
        ([("webhook", "https://example.com/h"), ("webhook_events", "start,finished")], "webhook_events"),
        ([("webhook", "https://example.com/h"), ("webhook_events", "")], "webhook_events"),
    ],
)
def test_bad_webhook_events_are_422(
    api: httpx.Client, redis: Redis, settings: Settings, fields: list, message: str
) -> None:
    response = post(api, image(), [*TEXT, *fields])
    assert response.status_code == 422, response.text
    assert message in response.text
    assert_nothing_happened(redis, settings)


@pytest.fixture
def private_api(settings: Settings) -> Iterator[httpx.Client]:
    allowed = settings.model_copy(update={"webhook_allow_private": True})
    with (
        Gateway(allowed) as gateway,
        httpx.Client(base_url=gateway.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=30) as client,
    ):
        yield client


def test_allowed_private_webhook_is_stored_with_its_events(private_api: httpx.Client, redis: Redis) -> None:
    response = post(
        private_api, image(), [*TEXT, ("webhook", "http://127.0.0.1:9/h"), ("webhook_events", "start, stage,start")]
    )
    assert response.status_code == 202, response.text
    record = PlanRecords(redis).get(response.json()["id"])
    assert record is not None and record.spec.webhook is not None
    assert record.spec.webhook.url == "http://127.0.0.1:9/h"
    assert record.spec.webhook.events == ["start", "stage"]
    plain = post(private_api, image(), TEXT).json()
    default = PlanRecords(redis).get(plain["id"])
    assert default is not None and default.spec.webhook is None
    assert redis.llen(f"rq:queue:{WEBHOOK_QUEUE}") == 0


def test_canceling_enqueues_the_completed_event_with_the_canceled_document(
    private_api: httpx.Client, redis: Redis
) -> None:
    plan = post(private_api, image(), [*TEXT, ("webhook", "http://127.0.0.1:9/h")]).json()
    assert private_api.post(f"/v1/plans/{plan['id']}/cancel").status_code == 202
    job = Job.fetch(f"msg_{plan['id']}_completed", connection=redis, serializer=JSONSerializer)
    delivery = Delivery.model_validate(job.args[0])
    assert delivery.event == "completed" and delivery.url == "http://127.0.0.1:9/h"
    record = PlanRecords(redis).get(plan["id"])
    assert record is not None
    assert json.loads(delivery.body) == json.loads(plan_json(record))
    assert json.loads(delivery.body)["status"] == "canceled"
    assert [r.decode() for r in redis.lrange(f"rq:queue:{WEBHOOK_QUEUE}", 0, -1)] == [job.id]
    assert job.retry_intervals and job.retries_left == len(job.retry_intervals)


def test_the_webhook_secret_is_per_key_stable_and_needs_a_key(gateway: Gateway) -> None:
    def secret(key: str) -> str:
        response = httpx.get(f"{gateway.url}/v1/webhook-secret", headers={"Authorization": f"Bearer {key}"})
        assert response.status_code == 200, response.text
        return response.json()["secret"]

    first = secret(API_KEY)
    assert first.startswith("whsec_") and len(base64.b64decode(first[6:])) == 32
    assert secret(API_KEY) == first
    assert secret(OTHER_KEY) != first
    assert httpx.get(f"{gateway.url}/v1/webhook-secret").status_code == 401


def test_anonymous_mode_has_one_secret_for_the_deployment(settings: Settings) -> None:
    anonymous = settings.model_copy(update={"allow_anonymous": True, "api_keys": ""})
    with Gateway(anonymous) as gateway:
        secrets = {httpx.get(f"{gateway.url}/v1/webhook-secret").json()["secret"] for _ in range(2)}
    assert len(secrets) == 1
