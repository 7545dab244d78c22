"""A small HTTP client of the gateway, used by the `lvp` CLI (and handy in scripts)."""

import json
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx

from shared.schemas.plan import TERMINAL

STREAM_READ_S = 60.0
"""Longest silence on an event stream before reconnecting (the gateway sends a keep-alive every 15 s)."""
RECONNECT_S = 2.0
"""Pause before reconnecting: the gateway's advertised SSE `retry`."""
GIVE_UP_S = 300.0
"""How long `follow` goes on failing to reach the gateway (connection errors, 502-504) before it gives up."""
UNAVAILABLE = (502, 503, 504)


class ApiError(Exception):
    def __init__(self, response: httpx.Response) -> None:
        try:
            problem = response.json()
            message = f"{problem.get('title', 'error')}: {problem.get('detail', '')}"
        except ValueError:
            message = response.text[:200]
        super().__init__(f"HTTP {response.status_code} {message}")
        self.status = response.status_code


class Client:
    def __init__(self, url: str, api_key: str = "", timeout_s: float = 60) -> None:
        headers = {"Authorization": f"Bearer {api_key}"} if api_key else {}
        self.http = httpx.Client(base_url=url, headers=headers, timeout=timeout_s)

    def _call(self, method: str, path: str, **kwargs: object) -> httpx.Response:
        response = self.http.request(method, path, **kwargs)  # type: ignore[arg-type]
        if response.status_code >= 400:
            raise ApiError(response)
        return response

    def submit(self, image: Path, instructions: list[str], **options: object) -> dict:
        # Text fields go in as parts without a filename: httpx's `data=` cannot repeat a field.
        parts: list[tuple[str, tuple]] = [("instruction", (None, text)) for text in instructions]
        parts += [
            (k, (None, json.dumps(v) if isinstance(v, (dict, list)) else str(v)))
            for k, v in options.items()
            if v is not None
        ]
        parts.append(("image", (image.name, image.read_bytes(), "application/octet-stream")))
        return self._call("POST", "/v1/plans", files=parts).json()

    def plan(self, plan_id: str) -> dict:
        return self._call("GET", f"/v1/plans/{plan_id}").json()

    def export(self, plan_id: str, export_format: str) -> bytes:
        """The plan's export file: `mcap` (ROS 2 MCAP) or `lerobot` (a LeRobot dataset as a tar archive)."""
        return self._call("GET", f"/v1/plans/{plan_id}/export", params={"format": export_format}).content

    def cancel(self, plan_id: str) -> dict:
        return self._call("POST", f"/v1/plans/{plan_id}/cancel").json()

    def follow(self, plan_id: str) -> Iterator[dict]:
        """The plan's status documents from its event stream, as they change, to the end of a finished plan's
        stream. A dropped connection, or a gateway that is unreachable or answers 502-504 (Redis down, say), is
        tried again for up to GIVE_UP_S: the stream starts over with the current status, so nothing is lost. Other
        errors raise ApiError."""
        path = f"/v1/{'extractions' if plan_id.startswith('ex_') else 'plans'}/{plan_id}/events"
        timeout = httpx.Timeout(self.http.timeout.connect, read=STREAM_READ_S)
        failing_since: float | None = None
        last: dict | None = None
        while True:
            try:
                with self.http.stream("GET", path, timeout=timeout) as response:
                    if response.status_code >= 400:
                        response.read()
                        raise ApiError(response)
                    failing_since = None
                    for plan in status_events(response):
                        yield plan
                        last = plan
                if last is not None and last["status"] in TERMINAL:
                    return
            except (httpx.TransportError, ApiError) as error:
                if isinstance(error, ApiError) and error.status not in UNAVAILABLE:
                    raise
                failing_since = failing_since or time.monotonic()
                if time.monotonic() - failing_since > GIVE_UP_S:
                    raise
            time.sleep(RECONNECT_S)

    def wait(self, plan_id: str, show: bool = True) -> dict:
        """Follow the plan to its end (with a progress bar on stderr when `show`); the final status document."""
        plan: dict = {}
        for plan in self.follow(plan_id):
            if show:
                _progress_bar(plan)
        if show:
            sys.stderr.write("\n")
        return plan

    def download(self, plan: dict, out: Path) -> list[Path]:
        """Every artifact of the manifest into `out/<plan id>/`, keeping its relative name."""
        folder = out / plan["id"]
        manifest = self._call("GET", plan["links"]["manifest.json"]).json()
        written = []
        for entry in [*manifest["artifacts"], {"name": "manifest.json"}]:
            target = folder / entry["name"]
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(self._call("GET", f"{plan['links']['self']}/artifacts/{entry['name']}").content)
            written.append(target)
        return written


def status_events(response: httpx.Response) -> Iterator[dict]:
    """The `status` events of a server-sent event stream, parsed, as they arrive (comments and other events are
    skipped)."""
    name, data = "message", []
    for line in response.iter_lines():
        if not line:
            if name == "status" and data:
                yield json.loads("\n".join(data))
            name, data = "message", []
        elif not line.startswith(":"):
            field, _, value = line.partition(":")
            value = value.removeprefix(" ")
            if field == "event":
                name = value
            elif field == "data":
                data.append(value)


def _progress_bar(plan: dict, width: int = 30) -> None:
    filled = int(plan["progress"] * width)
    phase = plan["phase"] + (f" stage {plan['stage']}/{plan['num_stages']}" if plan.get("stage") else "")
    sys.stderr.write(
        f"\r{plan['id']} [{'#' * filled}{'.' * (width - filled)}] {plan['progress']:4.0%} "
        f"{plan['status']:<9} {phase:<22}"
    )
    sys.stderr.flush()
