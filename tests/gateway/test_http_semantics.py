"""HTTP semantics of the gateway over real HTTP: HEAD on every GET route (same status and headers, no body),
304 for a matching If-None-Match, and every error, range errors and 405 included, as application/problem+json."""

import httpx
import pytest

from services.gateway.app import create_app
from shared.settings import Settings
from tests.gateway.test_plan_chain import submit

PROBLEM = "application/problem+json"
COMPARED = (
    "content-type",
    "content-length",
    "etag",
    "last-modified",
    "accept-ranges",
    "cache-control",
    "retry-after",
    "www-authenticate",
    "content-security-policy",
)


def get_paths(settings: Settings, plan: str) -> list[str]:
    """A real path for every GET route of the app (FastAPI keeps included routers' routes behind a context)."""
    routes = []
    for route in create_app(settings).routes:
        contexts = getattr(route, "effective_route_contexts", None)
        routes += [(c.path, c.methods) for c in contexts()] if contexts else [(route.path, route.methods)]
    return [
        path.replace("{name:path}", "{name}").format(id=plan, name="input.png")
        for path, methods in routes
        if "GET" in methods and not path.startswith(("/docs", "/redoc"))
    ]


@pytest.fixture
def plan(api: httpx.Client) -> str:
    return submit(api, 1).json()["id"]


def test_head_answers_like_get_without_a_body(api: httpx.Client, settings: Settings, plan: str) -> None:
    paths = get_paths(settings, plan)
    assert f"/v1/plans/{plan}/events" in paths and "/openapi.json" in paths
    for path in paths:
        with api.stream("GET", path, timeout=10) as got:  # the head only: an event stream goes on
            status, headers = got.status_code, got.headers
        head = api.head(path, timeout=10)
        assert head.status_code == status and head.content == b"", path
        for name in COMPARED:
            if (path, name) != ("/metrics", "content-length"):  # it counts the requests in between
                assert head.headers.get(name) == headers.get(name), (path, name)


def test_if_none_match_with_the_current_etag_is_304(api: httpx.Client, plan: str) -> None:
    path = f"/v1/plans/{plan}/artifacts/input.png"
    first = api.get(path)
    etag = first.headers["etag"]
    again = api.get(path, headers={"If-None-Match": etag})
    assert again.status_code == 304 and again.content == b"" and again.headers["etag"] == etag
    assert api.get(path, headers={"If-None-Match": f'"other", W/{etag}'}).status_code == 304
    assert api.get(path, headers={"If-None-Match": '"other"'}).status_code == 200


@pytest.mark.parametrize("range_header,status", [("bytes=99999999-", 416), ("bytes=5-2", 400), ("pages=1-2", 400)])
def test_range_errors_are_problems(api: httpx.Client, plan: str, range_header: str, status: int) -> None:
    response = api.get(f"/v1/plans/{plan}/artifacts/input.png", headers={"Range": range_header})
    assert response.status_code == status
    assert response.headers["content-type"].startswith(PROBLEM)
    assert response.json()["status"] == status
    if status == 416:
        assert response.headers["content-range"].startswith("bytes */")


def test_a_range_is_served(api: httpx.Client, plan: str) -> None:
    response = api.get(f"/v1/plans/{plan}/artifacts/input.png", headers={"Range": "bytes=0-7"})
    assert response.status_code == 206 and response.content == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("method,path", [("PUT", "/v1/plans"), ("DELETE", "/healthz"), ("PATCH", "/v1/plans/x")])
def test_method_not_allowed_is_a_problem(api: httpx.Client, method: str, path: str) -> None:
    response = api.request(method, path)
    assert response.status_code == 405 and "allow" in response.headers
    assert response.headers["content-type"].startswith(PROBLEM)
    assert response.json()["title"] == "Method not allowed"
