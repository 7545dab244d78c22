"""One structured line per request, X-Request-ID accepted, generated, returned and stored with the plan; the API
key never logged. And the log formats of shared.logs."""

import json
import logging
import time

import httpx
import pytest
from redis import Redis

from services.gateway.deps import owner_of
from shared.logs import FIELDS, JsonFormatter, TextFormatter, event
from shared.records import PlanRecords
from tests.conftest import API_KEY, Gateway
from tests.gateway.test_admission import AUTH, post
from tests.images import scene


def request_lines(caplog: pytest.LogCaptureFixture) -> list[dict[str, object]]:
    return [getattr(r, FIELDS) for r in caplog.records if r.name == "lvp.access"]


def line_of(caplog: pytest.LogCaptureFixture, request_id: str) -> dict[str, object]:
    """The request's line, written once its answer went out: a moment after the client has it."""
    deadline = time.monotonic() + 5
    while not (lines := [line for line in request_lines(caplog) if line["request_id"] == request_id]):
        assert time.monotonic() < deadline, f"no request line for {request_id}"
        time.sleep(0.01)
    [line] = lines
    return line


def test_a_request_id_is_returned_logged_and_stored_with_the_plan(
    gateway: Gateway, redis: Redis, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.INFO, logger="lvp.access")
    parts = [("image", ("a.jpg", scene(), "image/jpeg")), ("instruction", (None, "pick it up"))]
    headers = AUTH | {"X-Request-ID": "client-req.42:a/b+c="}
    answer = httpx.post(f"{gateway.url}/v1/plans", files=parts, headers=headers, timeout=60)
    assert answer.status_code == 202
    assert answer.headers["x-request-id"] == "client-req.42:a/b+c="
    record = PlanRecords(redis).get(answer.json()["id"])
    assert record is not None and record.spec.request_id == "client-req.42:a/b+c="
    line = line_of(caplog, "client-req.42:a/b+c=")
    assert line["method"] == "POST" and line["route"] == "/v1/plans" and line["status"] == 202
    assert isinstance(line["duration_ms"], float) and line["duration_ms"] > 0
    assert line["key"] == owner_of(API_KEY)[:12]
    assert API_KEY not in caplog.text and all(API_KEY not in json.dumps(x) for x in request_lines(caplog))


def test_a_request_without_an_id_gets_a_new_one_each_time(gateway: Gateway, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG, logger="lvp.access")  # probes are logged at DEBUG
    first, second = httpx.get(f"{gateway.url}/healthz"), httpx.head(f"{gateway.url}/healthz")
    ids = [first.headers["x-request-id"], second.headers["x-request-id"]]
    assert ids[0] != ids[1] and all(len(i) == 32 for i in ids)
    assert line_of(caplog, ids[0])["method"] == "GET" and line_of(caplog, ids[1])["method"] == "HEAD"
    assert line_of(caplog, ids[0])["key"] is None and line_of(caplog, ids[0])["route"] == "/healthz"
    assert {r.levelno for r in caplog.records if r.name == "lvp.access"} == {logging.DEBUG}


@pytest.mark.parametrize("given", ['x" injected=1', "a" * 129, "tab\there", "ünïcode"])
def test_a_request_id_that_is_not_a_short_token_is_400(
    gateway: Gateway, given: str, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.INFO, logger="lvp.access")
    answer = httpx.get(f"{gateway.url}/healthz", headers={"X-Request-ID": given.encode()})
    assert answer.status_code == 400
    assert answer.headers["content-type"] == "application/problem+json"
    assert "X-Request-ID" in answer.json()["detail"]
    assert answer.headers["x-request-id"] != given and len(answer.headers["x-request-id"]) == 32
    assert line_of(caplog, answer.headers["x-request-id"])["status"] == 400
    assert given not in caplog.text


def test_artifact_routes_log_their_template_not_their_path(gateway: Gateway, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="lvp.access")
    plan_id = post(gateway.url).json()["id"]
    answer = httpx.get(f"{gateway.url}/v1/plans/{plan_id}/artifacts/stages/1/video.mp4", headers=AUTH)
    assert answer.status_code == 404
    assert line_of(caplog, answer.headers["x-request-id"])["route"] == "/v1/plans/{id}/artifacts/{name}"


def formatted(formatter: logging.Formatter, **fields: object) -> str:
    logger = logging.getLogger("lvp.test-format")
    logger.setLevel(logging.INFO)
    records: list[logging.LogRecord] = []
    handler = logging.Handler()
    handler.emit = records.append  # type: ignore[method-assign]
    logger.addHandler(handler)
    try:
        event(logger, "request", **fields)
    finally:
        logger.removeHandler(handler)
    return formatter.format(records[0])


def test_json_lines_carry_the_fields_beside_the_message() -> None:
    line = json.loads(formatted(JsonFormatter(), status=202, route="/v1/plans", key=None))
    assert line["msg"] == "request" and line["level"] == "info" and line["logger"] == "lvp.test-format"
    assert line["status"] == 202 and line["route"] == "/v1/plans" and line["key"] is None
    assert line["ts"].endswith("+00:00")


def test_text_lines_append_the_fields_as_key_value_quoting_spaces() -> None:
    line = formatted(TextFormatter(), status=202, detail="two words", key=None)
    assert line.endswith(' INFO lvp.test-format request status=202 detail="two words"')
