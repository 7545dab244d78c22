"""HEAD on every GET route (RFC 9110 9.3.2): the request is routed as its GET, and only the head of the answer goes
out, the same status and headers (Content-Length included) without the body.

A response that can send its head alone (ArtifactResponse, for files) finds HEAD_KEY in the scope; any other is
cut off after its first body message, which also ends an event stream (the server then reports the client gone).
"""

from starlette.types import ASGIApp, Message, Receive, Scope, Send

HEAD_KEY = "lvp.head"


class HeadAsGet:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] != "HEAD":
            await self.app(scope, receive, send)
            return
        ended = False

        async def head_only(message: Message) -> None:
            nonlocal ended
            if ended:
                return
            if message["type"] == "http.response.body":
                ended = True
                message = {"type": "http.response.body", "body": b"", "more_body": False}
            await send(message)

        await self.app({**scope, "method": "GET", HEAD_KEY: True}, receive, head_only)
