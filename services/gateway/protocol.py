"""The gateway's HTTP/1.1 connection protocol: uvicorn's httptools protocol with the limits a server facing
untrusted clients needs, enforced per connection on the event loop.

uvicorn times out only idle keep-alive connections: one that sends nothing, half its headers, or a body at a
trickle is held forever, and beyond the process's descriptors nothing answers at all. Here:
- a connection beyond `max_connections` gets a 503 problem detail at once and is closed;
- request headers must be complete within `read_timeout_s` of their first byte (of the connection, for the first
  request), else 408;
- a request body must bring `min_body_rate x read_timeout_s` bytes in each `read_timeout_s`, else 408; time the
  gateway itself is not reading (flow control, an unanswered `Expect: 100-continue`) does not count;
- an answer sent before its request's body ended (a 413, a 401) stops the reading: the connection is half-closed
  and closed LINGER_S later, so that the client still reads the answer instead of a reset.
Errors the protocol writes itself (those above, and a malformed request's 400) are problem details too.
"""

import asyncio
from collections.abc import Callable
from dataclasses import dataclass
from http import HTTPStatus
from typing import ClassVar

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from services.gateway.problems import PROBLEM_JSON
from shared.errors import BadRequest, LVPError, Overloaded, RequestTimeout
from shared.schemas.common import Problem
from shared.settings import Settings

LINGER_S = 2.0
"""How long a connection answered early keeps reading (and dropping) what its client still sends."""
REFUSED_RETRY_AFTER_S = 1


@dataclass(frozen=True)
class Limits:
    max_connections: int
    read_timeout_s: float
    min_body_rate: float
    """Bytes per second."""

    @classmethod
    def of(cls, settings: Settings) -> "Limits":
        return cls(settings.max_connections, settings.read_timeout_s, settings.min_body_rate)


class GuardedProtocol(HttpToolsProtocol):
    """See the module. `limits` is set on the subclass that `guarded_protocol` makes."""

    limits: ClassVar[Limits]

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._timer: asyncio.TimerHandle | None = None
        self._lingering = False
        self._body_pending = False
        self._window_bytes = 0
        self._window_paused = False
        if len(self.connections) > self.limits.max_connections:
            self._refuse(
                Overloaded(
                    f"the gateway holds {self.limits.max_connections} connections; try again",
                    retry_after=REFUSED_RETRY_AFTER_S,
                )
            )
            return
        self._arm(self._headers_late)

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        if self._lingering:
            return
        if self._timer is None and not self._body_pending and (self.cycle is None or self.cycle.response_complete):
            self._arm(self._headers_late)  # bytes of a next request (or stray CRLFs) on a kept-alive connection
        super().data_received(data)

    def on_message_begin(self) -> None:
        super().on_message_begin()
        if self._timer is None:
            self._arm(self._headers_late)

    def on_headers_complete(self) -> None:
        self._disarm()
        self._body_pending = True
        self._start_window()
        super().on_headers_complete()

    def on_body(self, body: bytes) -> None:
        super().on_body(body)
        self._window_bytes += len(body)
        self._window_paused |= self.flow.read_paused

    def on_message_complete(self) -> None:
        self._body_pending = False
        self._disarm()
        super().on_message_complete()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if self._body_pending and not self.transport.is_closing():
            self._linger()

    def send_400_response(self, msg: str) -> None:
        self._refuse(BadRequest(f"malformed HTTP request: {msg}"))

    def _headers_late(self) -> None:
        self._timer = None
        if self.cycle is not None and not self.cycle.response_complete:
            self.transport.close()  # a pipelined request stalled behind a response still being written
            return
        self._refuse(RequestTimeout(f"the request headers did not arrive within {self.limits.read_timeout_s:g} s"))

    def _start_window(self) -> None:
        self._window_bytes = 0
        self._window_paused = self.flow.read_paused
        self._arm(self._check_body_rate)

    def _check_body_rate(self) -> None:
        self._timer = None
        if not self._body_pending:
            return
        waiting = (
            self._window_paused
            or self.flow.read_paused
            or (self.cycle is not None and self.cycle.waiting_for_100_continue)
        )
        least = self.limits.min_body_rate * self.limits.read_timeout_s
        if waiting or self._window_bytes >= least:
            self._start_window()
            return
        if self.cycle is not None and self.cycle.response_started:
            self.transport.close()  # too late for an answer of our own
            return
        self._refuse(
            RequestTimeout(
                f"the request body arrived at {self._window_bytes / self.limits.read_timeout_s:.0f} bytes/s; "
                f"at least {self.limits.min_body_rate:.0f} bytes/s is needed"
            )
        )

    def _refuse(self, error: LVPError) -> None:
        """Answer `error` as a problem detail of the protocol's own and close the connection."""
        problem = (
            Problem(type=f"/problems/{error.slug}", title=error.title, status=error.status, detail=error.detail)
            .model_dump_json(exclude_none=True)
            .encode()
        )
        extra = f"retry-after: {error.data['retry_after']}\r\n" if "retry_after" in error.data else ""
        head = (
            f"HTTP/1.1 {error.status} {HTTPStatus(error.status).phrase}\r\ncontent-type: {PROBLEM_JSON}\r\n"
            f"content-length: {len(problem)}\r\nconnection: close\r\n{extra}\r\n"
        )
        self.transport.write(head.encode() + problem)
        self._linger()

    def _linger(self) -> None:
        self._lingering = True
        self._disarm()
        self._unset_keepalive_if_required()
        self.flow.resume_reading()
        if self.transport.can_write_eof():
            self.transport.write_eof()
        self._timer = self.loop.call_later(LINGER_S, self.transport.close)

    def _arm(self, callback: Callable[[], None]) -> None:
        self._disarm()
        self._timer = self.loop.call_later(self.limits.read_timeout_s, callback)

    def _disarm(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None


def guarded_protocol(limits: Limits) -> type[GuardedProtocol]:
    """The protocol class to give uvicorn (`Config(http=...)`), with `limits` bound."""
    return type("GuardedProtocol", (GuardedProtocol,), {"limits": limits})
