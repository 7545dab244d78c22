"""The project's error hierarchy. Each error carries the HTTP status and title of its problem detail;
the gateway maps every one of them to application/problem+json in one handler."""

from collections.abc import Iterable, Mapping
from typing import Any


class LVPError(Exception):
    status = 500
    title = "Internal error"
    slug = "internal"

    def __init__(self, detail: str = "", **data: object) -> None:
        super().__init__(detail or self.title)
        self.detail = detail or self.title
        self.data = data


class InvalidInput(LVPError):
    status, title, slug = 422, "Invalid input", "invalid-input"


class FieldErrors(InvalidInput):
    """A validation failure with one entry per offending field ({"field", "message"}); the detail names the first
    (and how many more there are), so one line says what to fix."""

    def __init__(self, errors: list[dict[str, Any]]) -> None:
        first = errors[0]
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        super().__init__(f"{first['field']}: {first['message']}{more}", errors=errors)

    @classmethod
    def of(cls, errors: Iterable[Mapping[str, Any]], root: str = "body") -> "FieldErrors":
        """From pydantic's errors (ValidationError.errors()): each field its dotted location, `root` for the
        document itself."""
        return cls([{"field": ".".join(str(p) for p in e["loc"]) or root, "message": e["msg"]} for e in errors])


class BadRequest(LVPError):
    status, title, slug = 400, "Bad request", "bad-request"


class PayloadTooLarge(LVPError):
    status, title, slug = 413, "Payload too large", "payload-too-large"


class UnsupportedMedia(LVPError):
    status, title, slug = 415, "Unsupported media type", "unsupported-media"


class NotFound(LVPError):
    status, title, slug = 404, "Not found", "not-found"


class Conflict(LVPError):
    status, title, slug = 409, "Conflict", "conflict"


class Unauthorized(LVPError):
    status, title, slug = 401, "Unauthorized", "unauthorized"


class TooManyRequests(LVPError):
    status, title, slug = 429, "Too many requests", "rate-limited"


class Overloaded(LVPError):
    status, title, slug = 503, "Service overloaded", "overloaded"


class InsufficientStorage(LVPError):
    """The artifact store's file system is full (or below `LVP_STORE_MIN_FREE_MB`); retrying cannot help."""

    status, title, slug = 507, "Insufficient storage", "insufficient-storage"


class RequestTimeout(LVPError):
    """A client too slow to send its request: headers late, or a body below the minimum rate."""

    status, title, slug = 408, "Request timeout", "request-timeout"


class ExecutorFailed(LVPError):
    """The executor raised on a request instead of answering commands or a problem: the request cannot be
    executed, and the cause is in the executor's log."""

    status, title, slug = 422, "Execution failed", "execution-failed"


class JobCanceled(LVPError):
    """Raised inside a job when its plan was canceled; the worker stops the job cleanly."""

    status, title, slug = 409, "Canceled", "canceled"


class Superseded(LVPError):
    """Raised inside a job attempt once a newer attempt of the same job started: the older one stops and writes
    nothing more (see shared.records.Fence)."""

    status, title, slug = 409, "Superseded", "superseded"


class StageFailed(LVPError):
    """A stage could not produce its output (no hand found, unreachable trajectory, ...)."""

    status, title, slug = 422, "Stage failed", "stage-failed"


class Relayed(LVPError):
    """A problem a worker reported, answered by the gateway as it came (status, title, detail, report)."""

    def __init__(self, problem: dict[str, Any]) -> None:
        super().__init__(problem.get("detail", ""), report=problem.get("report"))
        self.status = int(problem.get("status", 500))
        self.title = problem.get("title", self.title)
        self.slug = problem.get("type", "/problems/internal").rsplit("/", 1)[-1]
