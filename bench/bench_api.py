"""Gateway benchmark on the local stack (embedded Redis unless LVP_REDIS_URL is set). Prints:

- GET /v1/plans/{id} requests/s next to the bare /healthz route of the same gateway process (ratio; target >= 0.5),
  in alternating windows
- POST /v1/plans requests/s with a 640x480 JPEG
- time from POST to the first planner job starting (target < 50 ms), from the plan record's own timestamps

Load comes from keep-alive connections in threads of this process; both GET figures share that client cost.
"""

import http.client
import io
import statistics
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from cli.stack import Stack, free_port

KEY = "bench-key"
THREADS = 4
DURATION_S = 5.0
ROUNDS = 10
"""The status and bare rates are measured in alternating windows of DURATION_S / ROUNDS, so that load from
other work on a shared machine falls on both alike."""


def jpeg_640x480() -> bytes:
    rng = np.random.default_rng(0)
    out = io.BytesIO()
    Image.fromarray(rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)).save(out, format="JPEG", quality=90)
    return out.getvalue()


def multipart(image: bytes, instruction: str) -> tuple[bytes, str]:
    boundary = uuid.uuid4().hex
    body = (
        (
            f'--{boundary}\r\nContent-Disposition: form-data; name="instruction"\r\n\r\n{instruction}\r\n'
            f'--{boundary}\r\nContent-Disposition: form-data; name="image"; filename="a.jpg"\r\n'
            f"Content-Type: image/jpeg\r\n\r\n"
        ).encode()
        + image
        + f"\r\n--{boundary}--\r\n".encode()
    )
    return body, f"multipart/form-data; boundary={boundary}"


def rate(
    port: int, method: str, path: str, body: bytes = b"", content_type: str = "", duration_s: float = DURATION_S
) -> float:
    """Requests per second over `duration_s` with THREADS keep-alive connections; every answer must be 2xx."""
    counts = [0] * THREADS
    deadline = time.monotonic() + duration_s
    headers = {"Authorization": f"Bearer {KEY}"} | ({"Content-Type": content_type} if content_type else {})

    def run(slot: int) -> None:
        connection = http.client.HTTPConnection("127.0.0.1", port)
        while time.monotonic() < deadline:
            connection.request(method, path, body=body or None, headers=headers)
            response = connection.getresponse()
            response.read()
            if response.status >= 300:
                raise RuntimeError(f"{method} {path} answered {response.status}")
            counts[slot] += 1

    threads = [threading.Thread(target=run, args=(i,)) for i in range(THREADS)]
    started = time.monotonic()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return sum(counts) / (time.monotonic() - started)


def post_to_start_ms(stack: Stack, image: bytes, samples: int = 10) -> list[float]:
    import httpx

    client = httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {KEY}"}, timeout=30)
    delays = []
    for _ in range(samples):
        plan = client.post(
            "/v1/plans",
            files={"image": ("a.jpg", image, "image/jpeg")},
            data={"instruction": "pick up the cup", "robot": "none"},
        ).json()
        while (state := client.get(f"/v1/plans/{plan['id']}").json())["stages"][0]["started_at"] is None:
            time.sleep(0.005)
        started = np.datetime64(state["stages"][0]["started_at"].replace("Z", ""))
        created = np.datetime64(state["created_at"].replace("Z", ""))
        delays.append((started - created) / np.timedelta64(1, "us") / 1000)
        client.post(f"/v1/plans/{plan['id']}/cancel")
        while client.get(f"/v1/plans/{plan['id']}").json()["stages"][0]["status"] == "running":
            time.sleep(0.01)
    return delays


def main() -> None:
    image = jpeg_640x480()
    with tempfile.TemporaryDirectory() as tmp:
        env = {"LVP_API_KEYS": KEY, "LVP_STORE": f"{tmp}/store"}
        with Stack(env=env, port=free_port(), data=Path(tmp)) as stack:
            delays = post_to_start_ms(stack, image)
            stack.processes["planner"].terminate()  # the queue just fills from here on
            body, content_type = multipart(image, "pick up the cup")
            post_rate = rate(stack.port, "POST", "/v1/plans", body, content_type)
            import httpx

            plan_id = httpx.get(f"{stack.url}/v1/plans?limit=1", headers={"Authorization": f"Bearer {KEY}"}).json()[
                "items"
            ][0]["id"]
            window = DURATION_S / ROUNDS
            rates = [
                (
                    rate(stack.port, "GET", "/healthz", duration_s=window),
                    rate(stack.port, "GET", f"/v1/plans/{plan_id}", duration_s=window),
                )
                for _ in range(ROUNDS)
            ]
            bare, status = (statistics.mean(column) for column in zip(*rates))
    print(f"GET /v1/plans/{{id}}: {status:8.0f} req/s")
    print(f"GET /healthz (bare): {bare:8.0f} req/s")
    print(f"status / bare ratio: {status / bare:8.2f}   (target >= 0.5)")
    print(f"POST /v1/plans (640x480 JPEG): {post_rate:8.1f} req/s")
    print(
        f"POST -> first planner job started: median {statistics.median(delays):.1f} ms, "
        f"max {max(delays):.1f} ms over {len(delays)} plans   (target < 50 ms)"
    )


if __name__ == "__main__":
    main()
