"""Schemathesis against openapi/openapi.json, over real HTTP on the running stack: for every route, generated
requests (valid and not) never get a 5xx, and every response conforms to the documented schema."""

import json
import os
from collections.abc import Iterator
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from redis import Redis

from cli.stack import EmbeddedRedis, Stack, free_port
from tests.conftest import API_KEY

SPEC = Path(__file__).resolve().parent.parent / "openapi" / "openapi.json"
EXAMPLES = 25


@pytest.fixture(scope="module")
def stack_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    folder = tmp_path_factory.mktemp("schemathesis")
    embedded = None if os.environ.get("LVP_REDIS_URL") else EmbeddedRedis(folder / "redis")
    url = os.environ.get("LVP_REDIS_URL") or embedded.url  # type: ignore[union-attr]
    Redis.from_url(url).flushdb()
    env = {
        "LVP_REDIS_URL": url,
        "LVP_STORE": str(folder / "store"),
        "LVP_API_KEYS": API_KEY,
        "LVP_RATE_LIMIT_PER_MINUTE": "100000",
    }
    with Stack(env=env, port=free_port(), data=folder / "stack") as stack:
        yield stack.url
    if embedded is not None:
        embedded.stop()


@pytest.fixture(scope="module")
def api_schema(stack_url: str) -> schemathesis.BaseSchema:
    schema = schemathesis.openapi.from_path(SPEC)
    schema.config.update(base_url=stack_url)
    return schema


OPERATIONS = [(path, method) for path, item in json.loads(SPEC.read_text())["paths"].items() for method in item]


@pytest.mark.parametrize("path,method", OPERATIONS, ids=[f"{m.upper()} {p}" for p, m in OPERATIONS])
def test_no_server_error_and_responses_match_the_schema(
    api_schema: schemathesis.BaseSchema, path: str, method: str
) -> None:
    operation = api_schema[path][method]

    @given(case=operation.as_strategy())
    @settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
    def check(case: schemathesis.Case) -> None:
        case.call_and_validate(
            headers={"Authorization": f"Bearer {API_KEY}"},
            timeout=60,
            checks=[schemathesis.checks.not_a_server_error, schemathesis.checks.response_schema_conformance],
        )

    check()
