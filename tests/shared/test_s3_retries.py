"""The S3 store retries with backoff when the server throttles (503 SlowDown) or the connection drops, and gives up
after `LVP_S3_MAX_ATTEMPTS` tries. Between the store and radosgw sits a real HTTP proxy that fails the first
requests as told, then forwards every request unchanged (the signature covers the Host header it keeps)."""

import http.client
import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import urlsplit

import pytest
from botocore.exceptions import ClientError
from redis import Redis

from shared.ids import new_id
from shared.s3_store import S3Store
from shared.settings import Settings
from tests.s3 import s3_settings

SLOW_DOWN = (
    b'<?xml version="1.0" encoding="UTF-8"?><Error><Code>SlowDown</Code>'
    b"<Message>Please reduce your request rate.</Message></Error>"
)


class FlakyProxy(ThreadingHTTPServer):
    """Fails the next `failures` requests by `mode` ("slow-down": 503 SlowDown; "drop": the connection closes with
    no answer), and forwards the others to `upstream`."""

    def __init__(self, upstream: str) -> None:
        super().__init__(("127.0.0.1", 0), ProxyHandler)
        self.upstream = urlsplit(upstream)
        self.failures, self.mode = 0, "slow-down"
        self.failed = self.forwarded = 0
        self.lock = threading.Lock()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.server_address[1]}"

    def fail_next(self, failures: int, mode: str) -> None:
        with self.lock:
            self.failures, self.mode, self.failed, self.forwarded = failures, mode, 0, 0

    def take_failure(self) -> str | None:
        with self.lock:
            if self.failures == 0:
                self.forwarded += 1
                return None
            self.failures -= 1
            self.failed += 1
            return self.mode


class ProxyHandler(BaseHTTPRequestHandler):
    server: FlakyProxy
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: object) -> None:
        pass

    def _any(self) -> None:
        body = self.rfile.read(int(self.headers.get("Content-Length") or 0))
        failure = self.server.take_failure()
        if failure == "drop":
            self.close_connection = True
            return
        if failure == "slow-down":
            self.send_response(503)
            self.send_header("Content-Type", "application/xml")
            self.send_header("Content-Length", str(len(SLOW_DOWN)))
            self.end_headers()
            self.wfile.write(SLOW_DOWN)
            return
        upstream = http.client.HTTPConnection(self.server.upstream.netloc, timeout=30)
        upstream.request(self.command, self.path, body=body, headers=dict(self.headers.items()))
        answer = upstream.getresponse()
        data = answer.read()
        self.send_response(answer.status)
        for name, value in answer.getheaders():
            if name.lower() not in ("transfer-encoding", "connection", "content-length"):
                self.send_header(name, value)
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(data)
        upstream.close()

    do_GET = do_PUT = do_POST = do_HEAD = do_DELETE = _any


@pytest.fixture
def proxy() -> Iterator[FlakyProxy]:
    settings = s3_settings(Settings())
    assert settings.s3_endpoint_url is not None
    server = FlakyProxy(settings.s3_endpoint_url)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server
    server.shutdown()
    server.server_close()


def store_through(proxy: FlakyProxy, settings: Settings, redis: Redis, attempts: int) -> S3Store:
    through = s3_settings(settings, s3_max_attempts=attempts)
    return S3Store.from_settings(through.model_copy(update={"s3_endpoint_url": proxy.url}), redis)


@pytest.mark.parametrize("mode", ["slow-down", "drop"])
def test_throttled_or_dropped_requests_are_retried(
    proxy: FlakyProxy, settings: Settings, redis: Redis, mode: str
) -> None:
    store, plan_id = store_through(proxy, settings, redis, attempts=4), new_id("pl")
    proxy.fail_next(3, mode)
    store.put(plan_id, "trajectory.json", b'{"ok": true}')
    assert (proxy.failed, proxy.forwarded) == (3, 1)
    proxy.fail_next(2, mode)
    assert store.get(plan_id, "trajectory.json") == b'{"ok": true}'
    assert (proxy.failed, proxy.forwarded) == (2, 1)
    store.delete_plan(plan_id)


def test_the_store_gives_up_after_its_attempts(proxy: FlakyProxy, settings: Settings, redis: Redis) -> None:
    store = store_through(proxy, settings, redis, attempts=3)
    proxy.fail_next(100, "slow-down")
    with pytest.raises(ClientError, match="SlowDown"):
        store.get(new_id("pl"), "trajectory.json")
    assert (proxy.failed, proxy.forwarded) == (3, 0)
