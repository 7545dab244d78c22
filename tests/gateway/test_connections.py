"""The gateway's Redis clients under load and with Redis gone, over real sockets: load waits for a pooled
connection instead of failing, and every route answers within 2 s when Redis is unreachable or hung."""

import asyncio
import socket
import threading
import time
from collections.abc import Iterator

import httpx
import pytest

from cli.stack import free_port
from shared.ids import new_id
from shared.settings import Settings
from tests.conftest import API_KEY, Gateway
from tests.gateway.test_plan_chain import submit
from tests.images import scene

AUTH = {"Authorization": f"Bearer {API_KEY}"}
CONCURRENT = 300


async def _statuses(url: str, paths: list[str]) -> list[int]:
    limits = httpx.Limits(max_connections=len(paths), max_keepalive_connections=0)
    async with httpx.AsyncClient(base_url=url, headers=AUTH, limits=limits, timeout=60) as client:
        answers = await asyncio.gather(*(client.get(path) for path in paths))
    return [a.status_code for a in answers]


def test_300_concurrent_status_reads_wait_for_the_pool_instead_of_failing(settings: Settings) -> None:
    """Unknown ids are never cached, so every request reads Redis at once: far more than the pool holds."""
    with Gateway(settings.model_copy(update={"redis_pool_size": 4})) as gateway:
        codes = asyncio.run(_statuses(gateway.url, [f"/v1/plans/{new_id('pl')}" for _ in range(CONCURRENT)]))
    assert codes.count(404) == CONCURRENT, {code: codes.count(code) for code in set(codes)}


def test_300_concurrent_status_reads_of_a_plan_with_the_default_pool(gateway: Gateway, api: httpx.Client) -> None:
    plan = submit(api, 1).json()["id"]
    codes = asyncio.run(_statuses(gateway.url, [f"/v1/plans/{plan}" for _ in range(CONCURRENT)]))
    assert codes.count(200) == CONCURRENT, {code: codes.count(code) for code in set(codes)}


@pytest.fixture
def silent_server() -> Iterator[int]:
    """A TCP port that accepts connections and never answers: a hung Redis."""
    listener = socket.create_server(("127.0.0.1", 0))
    accepted: list[socket.socket] = []
    stop = threading.Event()

    def accept() -> None:
        listener.settimeout(0.1)
        while not stop.is_set():
            try:
                accepted.append(listener.accept()[0])
            except TimeoutError:
                continue

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield listener.getsockname()[1]
    stop.set()
    thread.join()
    for conn in accepted:
        conn.close()
    listener.close()


def _every_route(url: str) -> dict[str, httpx.Response]:
    """One request on each route that touches Redis, each timed."""
    plan = new_id("pl")
    image = [("image", ("a.jpg", scene(64, 48), "image/jpeg")), ("instruction", (None, "pick up the cup"))]
    requests = {
        "readyz": ("GET", "/readyz", {}),
        "list": ("GET", "/v1/plans", {}),
        "submit": ("POST", "/v1/plans", {"files": image}),
        "status": ("GET", f"/v1/plans/{plan}", {}),
        "events": ("GET", f"/v1/plans/{plan}/events", {}),
        "cancel": ("POST", f"/v1/plans/{plan}/cancel", {}),
        "execution": ("POST", f"/v1/plans/{plan}/executions", {"json": {"robot": "franka_panda"}}),
    }
    answers: dict[str, httpx.Response] = {}
    with httpx.Client(base_url=url, headers=AUTH, timeout=30) as client:
        for name, (method, path, extra) in requests.items():
            started = time.monotonic()
            answers[name] = client.request(method, path, **extra)
            answers[name].elapsed_s = time.monotonic() - started  # type: ignore[attr-defined]
    return answers


@pytest.mark.parametrize("down", ["refused", "hung"])
def test_every_route_answers_503_within_2_s_when_redis_is_down(
    settings: Settings, down: str, silent_server: int
) -> None:
    port = free_port() if down == "refused" else silent_server
    broken = settings.model_copy(update={"redis_url": f"redis://127.0.0.1:{port}/0"})
    with Gateway(broken, wait_for_updates=False) as gateway:
        answers = _every_route(gateway.url)
    slow = {name: round(a.elapsed_s, 2) for name, a in answers.items() if a.elapsed_s > 2.0}  # type: ignore[attr-defined]
    assert not slow, slow
    codes = {name: a.status_code for name, a in answers.items()}
    assert set(codes.values()) == {503}, codes
    assert all(a.headers["content-type"].startswith("application/problem+json") for a in answers.values())
    assert all("retry-after" in a.headers for a in answers.values())
