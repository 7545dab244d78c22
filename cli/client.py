"""The gateway's HTTP client: what the `lvp` CLI uses, and the Python client of the API (see the README)."""

import json
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import httpx

from cli.progress import Progress
from shared.schemas.plan import TERMINAL

STREAM_READ_S = 60.0
"""Longest silence on an event stream before reconnecting (the gateway sends a keep-alive every 15 s)."""
RECONNECT_S = 2.0
"""Pause before reconnecting: the gateway's advertised SSE `retry`."""
GIVE_UP_S = 300.0
"""How long `follow` goes on failing to reach the gateway (connection errors, 502-504) before it gives up."""
UNAVAILABLE = (502, 503, 504)


class ClientError(Exception):
    """The gateway could not be reached, or answered with an error or something that is not the API's answer."""


class ApiError(ClientError):
    """An error answer of the API: its status, and the problem detail's title and detail (RFC 9457)."""

    def __init__(self, response: httpx.Response) -> None:
        try:
            problem = response.json()
        except ValueError:
            problem = None
        if isinstance(problem, dict) and "title" in problem:
            message = f"{problem['title']}: {problem.get('detail', '')}"
        else:  # not the gateway's problem document (another server at that URL, or a proxy's page)
            message = " ".join(response.text.split())[:200] or response.reason_phrase
        super().__init__(f"HTTP {response.status_code} {message}")
        self.status = response.status_code


class Unreachable(ClientError):
    def __init__(self, url: str, error: httpx.TransportError) -> None:
        if isinstance(error, httpx.TimeoutException):
            super().__init__(f"the gateway at {url} did not answer in time ({type(error).__name__})")
        else:
            super().__init__(f"cannot reach the gateway at {url}: {str(error) or type(error).__name__}")


class Client:
    """The gateway's API from Python: submit a plan, follow it, read its status and documents, download it.

    Every method raises ApiError for an error answer and Unreachable when the gateway cannot be reached (both
    ClientError). Plan ids (`pl_...`) and extraction ids (`ex_...`) work alike where both make sense."""

    def __init__(self, url: str, api_key: str = "", timeout_s: float = 60) -> None:
        parts = urlsplit(url)
        if parts.scheme not in ("http", "https") or not parts.netloc:
            raise ValueError(f"the gateway URL must be http://host[:port] or https://..., got {url!r}")
        headers = {"Authorization": f"Bearer {api_key}"} if api_key else {}
        self.url = url.rstrip("/")
        self.http = httpx.Client(base_url=url, headers=headers, timeout=timeout_s)

    def _call(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        try:
            response = self.http.request(method, path, **kwargs)
        except httpx.TransportError as error:
            raise Unreachable(self.url, error) from error
        if response.status_code >= 400:
            raise ApiError(response)
        return response

    def _json(self, method: str, path: str, **kwargs: Any) -> dict[str, Any]:
        response = self._call(method, path, **kwargs)
        try:
            document = response.json()
        except ValueError:
            document = None
        if not isinstance(document, dict):
            raise ClientError(f"{method} {self.url}{path} did not answer a JSON document: is that the gateway?")
        return document

    def submit(
        self, image: Path, instructions: list[str], depth: Path | None = None, **options: object
    ) -> dict[str, Any]:
        """POST /v1/plans: the image file, one instruction per stage, an optional depth map (16-bit PNG, mm) and
        the plan's options as keyword arguments (the API's field names; None: left out; a dict such as
        `intrinsics` goes as JSON, a list such as `webhook_events` comma-separated). The queued plan."""
        # Text fields go in as parts without a filename: httpx's `data=` cannot repeat a field.
        parts: list[tuple[str, tuple[str | None, Any] | tuple[str, bytes, str]]] = [
            ("instruction", (None, text)) for text in instructions
        ]
        parts += [(k, (None, _form_value(v))) for k, v in options.items() if v is not None]
        parts.append(("image", (image.name, image.read_bytes(), "application/octet-stream")))
        if depth is not None:
            parts.append(("depth", (depth.name, depth.read_bytes(), "image/png")))
        return self._json("POST", "/v1/plans", files=parts)

    def plan(self, plan_id: str) -> dict[str, Any]:
        """The status document of a plan or an extraction."""
        return self._json("GET", _root(plan_id))

    def plans(self, limit: int = 20, cursor: str | None = None) -> dict[str, Any]:
        """A page of the caller's plans, newest first: `items` and the `next_cursor` to pass for the next page."""
        params: dict[str, str | int] = {"limit": limit, **({"cursor": cursor} if cursor else {})}
        return self._json("GET", "/v1/plans", params=params)

    def cancel(self, plan_id: str) -> dict[str, Any]:
        return self._json("POST", f"{_root(plan_id)}/cancel")

    def export(self, plan_id: str, export_format: str) -> bytes:
        """The plan's export file: `mcap` (ROS 2 MCAP) or `lerobot` (a LeRobot dataset as a tar archive)."""
        return self._call("GET", f"{_root(plan_id)}/export", params={"format": export_format}).content

    def document(self, plan: dict[str, Any], name: str) -> dict[str, Any] | None:
        """One of a plan's JSON documents by its link name (`trajectory`, `commands`), None while it has none."""
        link = plan["links"].get(name)
        return self._json("GET", link) if link else None

    def follow(self, plan_id: str) -> Iterator[dict[str, Any]]:
        """The plan's status documents from its event stream, as they change, to the end of a finished plan's
        stream. Once the gateway was reached, a dropped connection, or a gateway that is unreachable or answers
        502-504 (Redis down, say), is tried again for up to GIVE_UP_S: the stream starts over with the current
        status, so nothing is lost. Other errors raise ApiError; a gateway never reached raises Unreachable."""
        path = f"{_root(plan_id)}/events"
        timeout = httpx.Timeout(self.http.timeout.connect, read=STREAM_READ_S)
        failing_since: float | None = None
        last: dict[str, Any] | None = None
        reached = False
        while True:
            try:
                with self.http.stream("GET", path, timeout=timeout) as response:
                    reached = True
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
                # A gateway never reached is a wrong URL more likely than an outage: no point in waiting for it.
                if not reached or time.monotonic() - failing_since > GIVE_UP_S:
                    if isinstance(error, httpx.TransportError):
                        raise Unreachable(self.url, error) from error
                    raise
            time.sleep(RECONNECT_S)

    def wait(self, plan_id: str, show: bool = True) -> dict[str, Any]:
        """Follow the plan to its end (with a progress line on stderr when `show`); the final status document."""
        progress = Progress(sys.stderr) if show else None
        plan: dict[str, Any] = {}
        try:
            for plan in self.follow(plan_id):
                if progress is not None:
                    progress.update(plan)
        finally:
            if progress is not None:
                progress.close()
        return plan

    def download(self, plan: dict[str, Any], out: Path) -> list[Path]:
        """Every artifact of the manifest into `out/<plan id>/`, keeping its relative name."""
        folder, artifacts = out / plan["id"], f"{_root(plan['id'])}/artifacts"
        manifest = self._json("GET", f"{artifacts}/manifest.json")
        written = []
        for entry in [*manifest["artifacts"], {"name": "manifest.json"}]:
            target = folder / entry["name"]
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(self._call("GET", f"{artifacts}/{entry['name']}").content)
            written.append(target)
        return written


def _form_value(value: object) -> str:
    """A multipart text field: objects as JSON, lists comma-separated, as the API's form reads them."""
    if isinstance(value, dict):
        return json.dumps(value)
    if isinstance(value, list):
        return ",".join(str(item) for item in value)
    return str(value)


def _root(plan_id: str) -> str:
    return f"/v1/{'extractions' if plan_id.startswith('ex_') else 'plans'}/{plan_id}"


def status_events(response: httpx.Response) -> Iterator[dict[str, Any]]:
    """The `status` events of a server-sent event stream, parsed, as they arrive (comments and other events are
    skipped)."""
    name, data = "message", list[str]()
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
