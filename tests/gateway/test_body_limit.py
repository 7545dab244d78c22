"""Upload limits counted as the bytes arrive, over raw sockets: a chunked body (no Content-Length) or one whose
Content-Length lies gets its 413 problem detail as soon as it passes the route's limit, not after the whole body."""

import json
import select
import socket

from redis import Redis

from services.gateway.routes.executions import MAX_REQUEST_BYTES
from services.gateway.submissions import MAX_JSON_BYTES, MAX_PLAN_FORM_BYTES
from tests.conftest import API_KEY, Gateway

CHUNK = 1024 * 1024
SLACK = 16 * CHUNK
"""Bytes in flight in the loopback socket buffers when the answer comes."""
BOUNDARY = "lvp-test-boundary"


def _head(path: str, media: str, framing: str) -> bytes:
    return (
        f"POST {path} HTTP/1.1\r\nHost: test\r\nAuthorization: Bearer {API_KEY}\r\n"
        f"Content-Type: {media}\r\n{framing}\r\n\r\n"
    ).encode()


def read_response(sock: socket.socket) -> tuple[int, dict[str, str], bytes]:
    """Status, headers (lower-case names) and body of one HTTP/1.1 response with a Content-Length."""
    data = b""
    while b"\r\n\r\n" not in data:
        more = sock.recv(65536)
        assert more, "connection closed before a response"
        data += more
    head, _, body = data.partition(b"\r\n\r\n")
    lines = head.decode().split("\r\n")
    headers = dict(line.lower().split(": ", 1) for line in lines[1:])
    while len(body) < int(headers.get("content-length", 0)):
        body += sock.recv(65536)
    return int(lines[0].split()[1]), headers, body


def send_until_answered(
    url: str, head: bytes, parts: list[bytes], chunked: bool, most: int
) -> tuple[int, dict[str, str], bytes, int]:
    """Send `head`, then the body `parts` (repeating the last) until the server answers or `most` body bytes are
    sent; the answer and the body bytes sent by then."""
    host, port = url.removeprefix("http://").split(":")
    sent = 0
    with socket.create_connection((host, int(port)), timeout=30) as sock:
        sock.sendall(head)
        while sent < most and not select.select([sock], [], [], 0)[0]:
            part = parts.pop(0) if len(parts) > 1 else parts[0]
            try:
                sock.sendall(b"%x\r\n%s\r\n" % (len(part), part) if chunked else part)
            except (BrokenPipeError, ConnectionResetError):
                break
            sent += len(part)
        sock.settimeout(10)
        status, headers, body = read_response(sock)
    return status, headers, body, sent


def assert_413_problem(status: int, headers: dict[str, str], body: bytes) -> None:
    assert status == 413, body
    assert headers["content-type"].startswith("application/problem+json")
    assert json.loads(body)["type"] == "/problems/payload-too-large"


def test_chunked_multipart_image_is_cut_off_at_the_limit(gateway: Gateway, redis: Redis) -> None:
    part_head = (
        f'--{BOUNDARY}\r\nContent-Disposition: form-data; name="image"; filename="a.png"\r\n'
        f"Content-Type: image/png\r\n\r\n"
    ).encode()
    head = _head("/v1/plans", f"multipart/form-data; boundary={BOUNDARY}", "Transfer-Encoding: chunked")
    status, headers, body, sent = send_until_answered(
        gateway.url, head, [part_head, b"\x89" * CHUNK], chunked=True, most=4 * MAX_PLAN_FORM_BYTES
    )
    assert_413_problem(status, headers, body)
    assert sent <= MAX_PLAN_FORM_BYTES + SLACK, sent
    assert not redis.keys("lvp:plan:*")


def test_chunked_json_body_is_cut_off_at_the_json_limit(gateway: Gateway) -> None:
    head = _head("/v1/plans", "application/json", "Transfer-Encoding: chunked")
    start = b'{"instruction": "pick up the cup", "image": "data:image/png;base64,'
    status, headers, body, sent = send_until_answered(
        gateway.url, head, [start, b"A" * CHUNK], chunked=True, most=4 * MAX_PLAN_FORM_BYTES
    )
    assert_413_problem(status, headers, body)
    assert sent <= MAX_JSON_BYTES + SLACK, sent


def test_chunked_execution_request_is_cut_off_at_its_limit(gateway: Gateway) -> None:
    head = _head("/v1/executions", "application/json", "Transfer-Encoding: chunked")
    status, headers, body, sent = send_until_answered(
        gateway.url, head, [b'{"trajectory": "', b"A" * CHUNK], chunked=True, most=8 * MAX_REQUEST_BYTES
    )
    assert_413_problem(status, headers, body)
    assert sent <= MAX_REQUEST_BYTES + SLACK, sent


def test_a_small_content_length_on_a_chunked_body_does_not_hide_it(gateway: Gateway) -> None:
    """Content-Length: 100 and Transfer-Encoding: chunked at once: either the framing is refused, or the body is
    counted as it comes; never read to its end past the limit."""
    head = _head("/v1/plans", "application/json", "Content-Length: 100\r\nTransfer-Encoding: chunked")
    status, headers, _, sent = send_until_answered(
        gateway.url, head, [b'{"image": "', b"A" * CHUNK], chunked=True, most=4 * MAX_PLAN_FORM_BYTES
    )
    assert status in (400, 413) and sent <= MAX_JSON_BYTES + SLACK, (status, sent)
    assert headers["content-type"].startswith("application/problem+json")


def test_a_content_length_over_the_limit_is_refused_before_the_body(gateway: Gateway) -> None:
    head = _head("/v1/plans", f"multipart/form-data; boundary={BOUNDARY}", f"Content-Length: {2**40}")
    status, headers, body, sent = send_until_answered(
        gateway.url, head, [b"x" * CHUNK], chunked=False, most=4 * MAX_PLAN_FORM_BYTES
    )
    assert_413_problem(status, headers, body)
    assert sent <= SLACK, sent
