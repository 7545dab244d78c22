"""Every error the gateway answers is application/problem+json (RFC 9457), and never a traceback."""

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from redis.exceptions import ConnectionError as RedisConnectionError
from redis.exceptions import TimeoutError as RedisTimeoutError
from starlette.exceptions import HTTPException

from services.gateway.body_limit import BodyTooLarge
from shared.errors import FieldErrors, InvalidInput, LVPError, PayloadTooLarge
from shared.schemas.common import Problem

log = logging.getLogger("lvp.gateway")
PROBLEM_JSON = "application/problem+json"


def problem_response(problem: Problem, headers: dict[str, str] | None = None) -> JSONResponse:
    return JSONResponse(
        problem.model_dump(exclude_none=True), status_code=problem.status, media_type=PROBLEM_JSON, headers=headers
    )


def _lvp_error(request: Request, exc: LVPError) -> JSONResponse:
    errors, report = exc.data.get("errors"), exc.data.get("report")
    headers = {"Retry-After": str(exc.data["retry_after"])} if "retry_after" in exc.data else None
    if exc.status == 401:
        headers = {**(headers or {}), "WWW-Authenticate": "Bearer"}
    return problem_response(
        Problem(
            type=f"/problems/{exc.slug}",
            title=exc.title,
            status=exc.status,
            detail=exc.detail,
            instance=request.url.path,
            errors=errors if isinstance(errors, list) else None,
            report=report if isinstance(report, dict) else None,
        ),
        headers,
    )


def _http_error(request: Request, exc: HTTPException) -> JSONResponse:
    title = {404: "Not found", 405: "Method not allowed"}.get(exc.status_code, "HTTP error")
    return problem_response(
        Problem(title=title, status=exc.status_code, detail=str(exc.detail), instance=request.url.path),
        getattr(exc, "headers", None),
    )


def _body_too_large(request: Request, exc: BodyTooLarge) -> JSONResponse:
    return _lvp_error(request, PayloadTooLarge(str(exc.detail)))


def _validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
    errors = exc.errors()
    return _lvp_error(request, FieldErrors.of(errors) if errors else InvalidInput("invalid request"))


def _redis_down(request: Request, exc: Exception) -> JSONResponse:
    log.warning("Redis unavailable on %s %s: %s", request.method, request.url.path, exc)
    return problem_response(
        Problem(
            type="/problems/unavailable",
            title="Service unavailable",
            status=503,
            detail="the plan database is unreachable; nothing was changed, try again",
            instance=request.url.path,
        ),
        {"Retry-After": "5"},
    )


def _unexpected(request: Request, exc: Exception) -> JSONResponse:
    log.exception("unhandled error on %s %s", request.method, request.url.path)
    return problem_response(
        Problem(
            type="/problems/internal",
            title="Internal error",
            status=500,
            detail="the server failed; the error was logged",
            instance=request.url.path,
        )
    )


def install(app: FastAPI) -> None:
    app.add_exception_handler(LVPError, _lvp_error)  # type: ignore[arg-type]
    app.add_exception_handler(HTTPException, _http_error)  # type: ignore[arg-type]
    app.add_exception_handler(BodyTooLarge, _body_too_large)  # type: ignore[arg-type]
    app.add_exception_handler(RequestValidationError, _validation_error)  # type: ignore[arg-type]
    app.add_exception_handler(RedisConnectionError, _redis_down)
    app.add_exception_handler(RedisTimeoutError, _redis_down)
    app.add_exception_handler(Exception, _unexpected)
