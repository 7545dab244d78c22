"""Request bodies counted as they arrive: a request whose body passes its route's limit answers 413 at once,
whatever its framing (Content-Length, chunked, or a Content-Length that lies), before the rest is read.

Starlette's own limiter answers a declared-too-long body with a text/plain 413 in place of whatever the route
answered (a 401, say); this one raises `BodyTooLarge` where the route reads, so every answer stays the route's own
problem detail.
"""

from collections.abc import Mapping

from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

DEFAULT_LIMIT_BYTES = 1024 * 1024
"""Every route not named in the limits: JSON options, cancel (no body), reads (none)."""


class BodyTooLarge(HTTPException):
    """A request body over `limit` bytes. An HTTPException, because FastAPI turns any other error raised while it
    reads a JSON body into a 400."""

    def __init__(self, limit: int) -> None:
        super().__init__(413, f"the request body is over {limit / 2**20:.1f} MiB, the most this route accepts")


class BodyLimit:
    """ASGI middleware: `limits` maps (method, path) to the most body bytes that route accepts."""

    def __init__(self, app: ASGIApp, limits: Mapping[tuple[str, str], int], default: int = DEFAULT_LIMIT_BYTES) -> None:
        self.app = app
        self.limits = limits
        self.default = default

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.limits.get((scope["method"], scope["path"]), self.default)
        declared = _content_length(scope)
        received = 0

        async def counted() -> Message:
            nonlocal received
            if declared is not None and declared > limit:
                raise BodyTooLarge(limit)
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise BodyTooLarge(limit)
            return message

        await self.app(scope, counted, send)


def _content_length(scope: Scope) -> int | None:
    for name, value in scope["headers"]:
        if name == b"content-length":
            return int(value) if value.isdigit() else None
    return None
