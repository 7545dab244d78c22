"""Connection limits of the gateway's HTTP protocol, over raw sockets against the served app: silent or slow
clients are timed out with a 408 problem detail, connections beyond LVP_MAX_CONNECTIONS get a 503 at once, and
the gateway keeps answering throughout."""

import json
import select
import socket
import time
from collections.abc import Iterator

import httpx
import pytest

from shared.settings import Settings
from tests.conftest import API_KEY, Gateway
from tests.gateway.test_body_limit import read_response

READ_TIMEOUT_S = 1.0
MIN_BODY_RATE = 20_000
MAX_CONNECTIONS = 8
LATE_S = 3.0
"""Well past READ_TIMEOUT_S: an answer later than this means the limit did not act."""


@pytest.fixture
def limited(settings: Settings) -> Iterator[Gateway]:
    limits = {"read_timeout_s": READ_TIMEOUT_S, "min_body_rate": MIN_BODY_RATE, "max_connections": MAX_CONNECTIONS}
    with Gateway(settings.model_copy(update=limits)) as gateway:
        yield gateway


def connect(gateway: Gateway) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", gateway.port), timeout=LATE_S)
    return sock


def assert_problem(sock: socket.socket, status: int, since: float) -> dict:
    code, headers, body = read_response(sock)
    assert code == status, body
    assert headers["content-type"].startswith("application/problem+json")
    assert headers["connection"] == "close"
    assert time.monotonic() - since < LATE_S
    assert sock.recv(1) == b"", "the connection stays open"
    return json.loads(body)


def test_a_connection_that_sends_nothing_gets_408(limited: Gateway) -> None:
    started = time.monotonic()
    with connect(limited) as sock:
        problem = assert_problem(sock, 408, started)
    assert problem["type"] == "/problems/request-timeout" and "headers" in problem["detail"]
    assert time.monotonic() - started >= READ_TIMEOUT_S


def test_half_sent_headers_get_408(limited: Gateway) -> None:
    started = time.monotonic()
    with connect(limited) as sock:
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: test\r\nX-Slow: ")
        for _ in range(4):  # a byte now and then does not extend the deadline
            time.sleep(READ_TIMEOUT_S / 4)
            sock.sendall(b"a")
        assert_problem(sock, 408, started)


def test_a_body_slower_than_the_minimum_rate_gets_408(limited: Gateway) -> None:
    started = time.monotonic()
    with connect(limited) as sock:
        sock.sendall(
            f"POST /v1/executions HTTP/1.1\r\nHost: test\r\nAuthorization: Bearer {API_KEY}\r\n"
            f"Content-Type: application/json\r\nContent-Length: 1000000\r\n\r\n".encode()
        )
        # 1000 bytes every 0.1 s, half the minimum rate, until the gateway answers
        while not select.select([sock], [], [], 0.1)[0] and time.monotonic() - started < LATE_S:
            sock.sendall(b" " * 1000)
        problem = assert_problem(sock, 408, started)
    assert "bytes/s" in problem["detail"]


def test_a_body_at_the_minimum_rate_is_read(limited: Gateway) -> None:
    """Twice the minimum rate for 2.5 read timeouts: the request reaches the route (a 422 for its content)."""
    body = b" " * int(2 * MIN_BODY_RATE * READ_TIMEOUT_S * 2.5) + b"{}"
    with connect(limited) as sock:
        sock.sendall(
            f"POST /v1/executions HTTP/1.1\r\nHost: test\r\nAuthorization: Bearer {API_KEY}\r\n"
            f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n".encode()
        )
        step = int(2 * MIN_BODY_RATE * 0.1)
        for start in range(0, len(body), step):
            sock.sendall(body[start : start + step])
            time.sleep(0.1)
        code, _, _ = read_response(sock)
    assert code == 422


def test_connections_beyond_the_cap_get_503_at_once_and_the_gateway_recovers(limited: Gateway) -> None:
    idle = [connect(limited) for _ in range(MAX_CONNECTIONS)]
    time.sleep(0.2)  # accepted by the server
    started = time.monotonic()
    with connect(limited) as extra:
        problem = assert_problem(extra, 503, started)
    assert time.monotonic() - started < 0.5 and "connections" in problem["detail"]
    for sock in idle:
        sock.close()
    time.sleep(0.2)
    assert httpx.get(f"{limited.url}/healthz", timeout=LATE_S).status_code == 200


def test_a_malformed_request_is_a_400_problem(limited: Gateway) -> None:
    started = time.monotonic()
    with connect(limited) as sock:
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: test\r\nContent-Length: 5\r\nTransfer-Encoding: chunked\r\n\r\n")
        assert_problem(sock, 400, started)
