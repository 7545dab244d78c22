"""Gateway load and resource limits, against a real gateway process (`python -m services.gateway`, default
settings; embedded Redis unless LVP_REDIS_URL is set). Bounded at about a minute. Prints:

- GET /v1/plans/{id} requests/s, p50 and p99 latency at 64 and 256 concurrent keep-alive connections, and how many
  answers were not 2xx (target 0)
- the gateway's peak RSS above idle while a client sends a 100 MB chunked body, multipart and JSON, to
  POST /v1/plans (target < 100 MB; each gets its 413 at the route's limit)
- how many idle connections the gateway holds before it refuses one (with a 503, target: it refuses and then
  answers /healthz)

Load comes from asyncio connections in this process, so on a small machine the client's cost is in the figures.
"""

import asyncio
import os
import select
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cli.stack import EmbeddedRedis, free_port
from services.gateway.protocol import LINGER_S
from tests.images import scene

KEY = "bench-key"
LOAD_S = 8.0
UPLOAD_BYTES = 100 * 1000 * 1000
CHUNK = 256 * 1024
BATCH = 50
"""Idle connections opened between two looks for a refusal."""


async def _client(port: int, request: bytes, deadline: float, latencies: list[float], codes: list[int]) -> None:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    while time.monotonic() < deadline:
        started = time.perf_counter()
        writer.write(request)
        head = await reader.readuntil(b"\r\n\r\n")
        length = next(
            int(line.split(b":")[1]) for line in head.split(b"\r\n") if line.lower().startswith(b"content-length:")
        )
        await reader.readexactly(length)
        latencies.append(time.perf_counter() - started)
        codes.append(int(head.split(b" ", 2)[1]))
    writer.close()


def status_load(port: int, plan: str, connections: int) -> tuple[float, float, float, int]:
    """Requests/s, p50 and p99 (ms) and the count of non-2xx answers with `connections` keep-alive clients."""
    request = (f"GET /v1/plans/{plan} HTTP/1.1\r\nHost: bench\r\nAuthorization: Bearer {KEY}\r\n\r\n").encode()
    latencies: list[float] = []
    codes: list[int] = []

    async def run() -> float:
        deadline = time.monotonic() + LOAD_S
        started = time.monotonic()
        await asyncio.gather(*(_client(port, request, deadline, latencies, codes) for _ in range(connections)))
        return time.monotonic() - started

    elapsed = asyncio.run(run())
    quantiles = statistics.quantiles(latencies, n=100)
    return len(latencies) / elapsed, quantiles[49] * 1000, quantiles[98] * 1000, sum(c >= 300 for c in codes)


def rss(pid: int) -> int:
    """Resident set size of process `pid`, bytes (Linux)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError(f"no VmRSS for process {pid}")


def peak_rss_during_upload(port: int, pid: int, media: str, first: bytes) -> tuple[float, int]:
    """Peak RSS above idle (MB) while UPLOAD_BYTES go out chunked to POST /v1/plans, and the status answered."""
    idle = rss(pid)
    peak = idle
    done = threading.Event()

    def sample() -> None:
        nonlocal peak
        while not done.is_set():
            peak = max(peak, rss(pid))
            time.sleep(0.005)

    sampler = threading.Thread(target=sample)
    sampler.start()
    with socket.create_connection(("127.0.0.1", port), timeout=30) as sock:
        sock.sendall(
            (
                f"POST /v1/plans HTTP/1.1\r\nHost: bench\r\nAuthorization: Bearer {KEY}\r\n"
                f"Content-Type: {media}\r\nTransfer-Encoding: chunked\r\n\r\n"
            ).encode()
        )
        sent, part = 0, first
        try:
            while sent < UPLOAD_BYTES:
                sock.sendall(b"%x\r\n%s\r\n" % (len(part), part))
                sent += len(part)
                part = b"A" * CHUNK
            sock.sendall(b"0\r\n\r\n")
        except (BrokenPipeError, ConnectionResetError):
            pass  # the gateway answered and closed before the end: what it is meant to do
        status = int(sock.recv(64).split(b" ", 2)[1])
    done.set()
    sampler.join()
    return (peak - idle) / 1e6, status


def idle_connections_held(port: int, most: int) -> tuple[int, int]:
    """Connections opened (and left silent) until one is answered at once, and that answer's status."""
    held: list[socket.socket] = []
    try:
        while len(held) < most:
            batch = [socket.create_connection(("127.0.0.1", port), timeout=5) for _ in range(BATCH)]
            held += batch
            poller = select.poll()
            for sock in batch:
                poller.register(sock, select.POLLIN)
            answered = {fd for fd, _ in poller.poll(200)}
            if answered:
                first = next(sock for sock in held if sock.fileno() in answered)
                return held.index(first), int(first.recv(64).split(b" ", 2)[1])
        return len(held), 0
    finally:
        for sock in held:
            sock.close()


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        redis = None if os.environ.get("LVP_REDIS_URL") else EmbeddedRedis(Path(tmp) / "redis")
        port = free_port()
        env = {
            **os.environ,
            "LVP_API_KEYS": KEY,
            "LVP_STORE": f"{tmp}/store",
            "LVP_PORT": str(port),
            "PYTHONPATH": str(ROOT),
            **({"LVP_REDIS_URL": redis.url} if redis else {}),
        }
        max_connections = int(env.get("LVP_MAX_CONNECTIONS", "1000"))
        gateway = subprocess.Popen([sys.executable, "-m", "services.gateway"], cwd=ROOT, env=env)
        try:
            url = f"http://127.0.0.1:{port}"
            deadline = time.monotonic() + 30
            while True:
                try:
                    if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                        break
                except httpx.TransportError:
                    if time.monotonic() > deadline:
                        raise
                time.sleep(0.1)
            plan = httpx.post(
                f"{url}/v1/plans",
                headers={"Authorization": f"Bearer {KEY}"},
                timeout=30,
                files=[("image", ("a.jpg", scene(), "image/jpeg")), ("instruction", (None, "pick up the cup"))],
            ).json()["id"]
            for connections in (64, 256):
                rate, p50, p99, bad = status_load(port, plan, connections)
                print(
                    f"GET /v1/plans/{{id}}, {connections:3d} connections: {rate:7.0f} req/s, p50 {p50:6.1f} ms, "
                    f"p99 {p99:6.1f} ms, non-2xx {bad}   (target 0)"
                )
            multipart_head = (
                b'--b\r\nContent-Disposition: form-data; name="image"; filename="a.png"\r\n'
                b"Content-Type: image/png\r\n\r\n"
            )
            for media, first in (
                ("multipart/form-data; boundary=b", multipart_head),
                ("application/json", b'{"instruction": "a", "image": "data:image/png;base64,'),
            ):
                extra, status = peak_rss_during_upload(port, gateway.pid, media, first)
                print(
                    f"100 MB chunked {media.split(';')[0]} upload: peak RSS {extra:5.1f} MB above idle, "
                    f"answered {status}   (target < 100 MB)"
                )
            time.sleep(LINGER_S + 0.5)  # the uploads' connections are gone
            held, status = idle_connections_held(port, max_connections + 2 * BATCH)
            alive = httpx.get(f"{url}/healthz", timeout=5).status_code
            print(
                f"idle connections held before refusing: {held} (LVP_MAX_CONNECTIONS {max_connections}); "
                f"the next got {status}; /healthz then answered {alive}   (target: refuses, stays up)"
            )
        finally:
            gateway.terminate()
            gateway.wait(10)
            if redis:
                redis.stop()


if __name__ == "__main__":
    main()
