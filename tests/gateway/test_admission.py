"""Idempotency-Key, per-key rate limit (429) and queue-depth backpressure (503), against a real Redis."""

import threading
from pathlib import Path

import httpx
from redis import Redis

from shared.settings import Settings
from tests.conftest import API_KEY, Gateway
from tests.gateway.test_plan_chain import submit
from tests.images import scene

AUTH = {"Authorization": f"Bearer {API_KEY}"}


def post(url: str, instruction: str = "pick up the cup", key: str | None = None) -> httpx.Response:
    headers = AUTH | ({"Idempotency-Key": key} if key else {})
    parts = [("image", ("a.jpg", scene(), "image/jpeg")), ("instruction", (None, instruction))]
    return httpx.post(f"{url}/v1/plans", files=parts, headers=headers, timeout=60)


def test_same_key_same_payload_returns_the_same_plan(gateway: Gateway, redis: Redis) -> None:
    first, again = post(gateway.url, key="k-1"), post(gateway.url, key="k-1")
    assert first.status_code == again.status_code == 202
    assert first.json()["id"] == again.json()["id"]
    assert len(redis.keys("lvp:plan:*")) == 1


def test_same_key_other_payload_is_422(gateway: Gateway, redis: Redis) -> None:
    assert post(gateway.url, key="k-2").status_code == 202
    response = post(gateway.url, "open the drawer", key="k-2")
    assert response.status_code == 422 and "different payload" in response.json()["detail"]
    assert len(redis.keys("lvp:plan:*")) == 1


def test_concurrent_retries_create_one_plan(gateway: Gateway, redis: Redis) -> None:
    answers: list[httpx.Response] = []
    threads = [threading.Thread(target=lambda: answers.append(post(gateway.url, key="k-3"))) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert {a.status_code for a in answers} == {202}
    assert len({a.json()["id"] for a in answers}) == 1
    assert len(redis.keys("lvp:plan:*")) == 1


def test_rate_limit_is_429_with_retry_after(settings: Settings, redis: Redis) -> None:
    with Gateway(settings.model_copy(update={"rate_limit_per_minute": 2})) as gateway:
        assert [post(gateway.url).status_code for _ in range(2)] == [202, 202]
        response = post(gateway.url)
        assert response.status_code == 429
        assert 1 <= int(response.headers["retry-after"]) <= 61
        assert response.headers["content-type"].startswith("application/problem+json")
    assert len(redis.keys("lvp:plan:*")) == 2


def test_queue_depth_backpressure_is_503_with_retry_after(settings: Settings, redis: Redis) -> None:
    with Gateway(settings.model_copy(update={"max_queue_depth": 1})) as gateway:
        assert post(gateway.url).status_code == 202
        response = post(gateway.url)
        assert response.status_code == 503 and int(response.headers["retry-after"]) > 0
    assert len(redis.keys("lvp:plan:*")) == 1


def test_other_key_is_denied_every_route_of_the_plan(api: httpx.Client, gateway: Gateway) -> None:
    plan = submit(api, 1).json()
    other = httpx.Client(base_url=gateway.url, headers={"Authorization": "Bearer test-key-2"})
    for method, path in [
        ("GET", ""),
        ("GET", "/video"),
        ("GET", "/trajectory"),
        ("GET", "/commands"),
        ("GET", "/artifacts/input.png"),
        ("POST", "/cancel"),
        ("POST", "/executions"),
    ]:
        body = {"robot": "franka_panda"} if path == "/executions" else None
        response = other.request(method, f"/v1/plans/{plan['id']}{path}", json=body)
        assert response.status_code == 404, (method, path)
    assert api.get(f"/v1/plans/{plan['id']}").json()["status"] == "queued"
    assert (
        httpx.get(f"{gateway.url}/v1/plans/{plan['id']}", headers={"Authorization": "Bearer wrong"}).status_code == 401
    )


def test_no_path_traversal_through_ids_or_artifact_names(api: httpx.Client, settings: Settings) -> None:
    plan = submit(api, 1).json()
    secret = Path(settings.store).parent / "secret.txt"
    secret.write_text("not yours")
    for name in (
        "../secret.txt",
        "..%2F..%2Fsecret.txt",
        "%2e%2e/%2e%2e/secret.txt",
        "stages/../../secret.txt",
        "/etc/passwd",
        "input.png/../../secret.txt",
    ):
        response = api.get(f"/v1/plans/{plan['id']}/artifacts/{name}")
        assert response.status_code == 404 and "not yours" not in response.text, name
    for plan_id in ("..", "pl_../../etc", "PL_01M9MJ", "pl_" + "0" * 25 + "/"):
        assert api.get(f"/v1/plans/{plan_id}", follow_redirects=True).status_code == 404, plan_id
