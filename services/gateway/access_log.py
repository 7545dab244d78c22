"""Every request: its request id, one structured log line, and its count and latency in the gateway's metrics.

The request id is the client's `X-Request-ID` when it is a short token (REQUEST_ID: what proxies and tracing
tools send, and nothing that could forge a log line), else a new one; a header that is not such a token is refused
with a 400 problem. The id is returned on every answer as `X-Request-ID`, kept in `request.state.request_id` for
the routes (a plan stores it in its spec, and its jobs' log lines carry it), and logged with the method, the route
template (never the path, which holds ids: one metric series per route), the status, the duration, and a digest
of the API key (never the key).
"""

import logging
import re
import secrets
import time

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from services.gateway.deps import owner_of
from services.gateway.head import HEAD_KEY
from services.gateway.metrics import GatewayMetrics
from services.gateway.problems import problem_response
from shared.logs import event
from shared.schemas.common import Problem

log = logging.getLogger("lvp.access")

REQUEST_ID = re.compile(r"[A-Za-z0-9._:+/=-]{1,128}")
REQUEST_ID_HEADER = b"x-request-id"
UNMATCHED = "unmatched"
"""The route label of a request no route matched (a 404): paths of unknown routes would make one series each."""
KEY_DIGEST_CHARS = 12
PROBES = {"/healthz", "/readyz", "/metrics"}
"""Routes that supervisors, health checks and Prometheus poll every few seconds: logged at DEBUG, lest they drown
the plans' lines (a stack that is starting answers /readyz 503 for a minute)."""


def new_request_id() -> str:
    return secrets.token_hex(16)


def key_digest(authorization: str) -> str | None:
    """The first characters of the digest plans are owned by (shared with deps.owner_of), for a bearer key."""
    scheme, _, key = authorization.partition(" ")
    if scheme.lower() != "bearer" or not key.strip():
        return None
    return owner_of(key.strip())[:KEY_DIGEST_CHARS]


def route_template(scope: Scope) -> str:
    """The path template of the route that served `scope` ("/v1/plans/{id}/artifacts/{name}"). FastAPI leaves the
    route in the scope with its template relative to its router's prefix, which is what the path holds before
    the part that the route's template, filled in, matched."""
    route = scope.get("route")
    template = getattr(route, "path_format", None)
    if template is None:
        return UNMATCHED
    try:
        matched = template.format(**scope.get("path_params", {}))
    except (KeyError, IndexError):  # a template this formatting cannot fill: the relative one still tells
        return str(template)
    path: str = scope["path"]
    return path.removesuffix(matched) + template if path.endswith(matched) else str(template)


class AccessLog:
    """ASGI middleware, inside HeadAsGet (which routes a HEAD as its GET, marked HEAD_KEY)."""

    def __init__(self, app: ASGIApp, metrics: GatewayMetrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = time.perf_counter()
        headers = dict(scope["headers"])
        given = headers.get(REQUEST_ID_HEADER, b"").decode("latin-1")
        valid = given == "" or REQUEST_ID.fullmatch(given) is not None
        request_id = given if given and valid else new_request_id()
        scope.setdefault("state", {})["request_id"] = request_id
        status = 500  # what the server answers when the app fails before it starts an answer

        async def send_with_id(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
                message = {
                    **message,
                    "headers": [*message.get("headers", []), (REQUEST_ID_HEADER, request_id.encode())],
                }
            await send(message)

        try:
            if valid:
                await self.app(scope, receive, send_with_id)
            else:
                refusal = Problem(
                    title="Bad request",
                    status=400,
                    detail="X-Request-ID must be 1 to 128 letters, digits or . _ : + / = -",
                    instance=scope["path"],
                )
                await problem_response(refusal)(scope, receive, send_with_id)
        finally:
            seconds = time.perf_counter() - started
            route = route_template(scope) if valid else UNMATCHED
            method = "HEAD" if scope.get(HEAD_KEY) else scope["method"]
            self.metrics.observe(method, route, status, seconds)
            event(
                log,
                "request",
                logging.DEBUG if route in PROBES else logging.INFO,
                method=method,
                route=route,
                status=status,
                duration_ms=round(seconds * 1000, 2),
                request_id=request_id,
                key=key_digest(headers.get(b"authorization", b"").decode("latin-1")),
            )
