"""The gateway: a thin FastAPI app over the plan records, the artifact store and the job queue.

It never imports torch, MediaPipe or Pinocchio: jobs are enqueued by dotted name.
"""

import asyncio
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.concurrency import run_in_threadpool
from fastapi.openapi.utils import get_openapi

from services.gateway import problems
from services.gateway.body_limit import BodyLimit
from services.gateway.connections import connect_gateway, connect_gateway_async
from services.gateway.executor_answers import ANSWER_TIMEOUT_S
from services.gateway.head import HeadAsGet
from services.gateway.openapi_bodies import EXTRA_SCHEMAS
from services.gateway.record_cache import RecordCache
from services.gateway.routes import executions, exports, extractions, health, plans, viewer
from services.gateway.submissions import MAX_EXTRACTION_FORM_BYTES, MAX_PLAN_FORM_BYTES
from services.gateway.views import plan_json
from shared.records import PlanRecords
from shared.retention import sweep
from shared.settings import Settings, get_settings
from shared.store import open_store

log = logging.getLogger("lvp.gateway")
SWEEP_INTERVAL_S = 3600
BODY_LIMITS = {
    ("POST", "/v1/plans"): MAX_PLAN_FORM_BYTES,
    ("POST", "/v1/extractions"): MAX_EXTRACTION_FORM_BYTES,
    ("POST", "/v1/executions"): executions.MAX_REQUEST_BYTES,
}
"""Routes that take more than body_limit.DEFAULT_LIMIT_BYTES."""
DESCRIPTION = "Image + instruction -> video plan of a hand doing the task -> hand trajectory -> robot commands."


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.redis = connect_gateway(settings)
        app.state.aredis = connect_gateway_async(settings)
        app.state.answers = connect_gateway(settings, command_timeout_s=ANSWER_TIMEOUT_S + 5)
        app.state.records = PlanRecords(app.state.redis, ttl_s=settings.retention_days * 86400)
        app.state.store = open_store(settings, app.state.redis)
        app.state.record_cache = RecordCache(app.state.aredis, plan_json)
        tasks = [
            asyncio.create_task(_sweep_forever(app, settings)),
            asyncio.create_task(app.state.record_cache.listen()),
        ]
        yield
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        app.state.redis.close()
        app.state.answers.close()
        await app.state.aredis.aclose()

    app = FastAPI(title="Large Video Planner", version="1.0.0", description=DESCRIPTION, lifespan=lifespan)
    app.state.settings = settings
    app.state.api_keys = settings.keys()
    problems.install(app)
    app.add_middleware(BodyLimit, limits=BODY_LIMITS)
    app.add_middleware(HeadAsGet)
    app.include_router(health.router)
    app.include_router(plans.router)
    app.include_router(extractions.router)
    app.include_router(executions.router)
    app.include_router(exports.router)
    app.include_router(viewer.router)
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    return app


async def _sweep_forever(app: FastAPI, settings: Settings) -> None:
    while True:
        try:
            await run_in_threadpool(sweep, app.state.store, app.state.records, settings.retention_days)
        except Exception:  # the store or Redis briefly unavailable: try again next round
            log.warning("retention sweep failed", exc_info=True)
        await asyncio.sleep(SWEEP_INTERVAL_S)


def _openapi(app: FastAPI) -> dict[str, Any]:
    if app.openapi_schema is None:
        schema = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
        components = schema.setdefault("components", {}).setdefault("schemas", {})
        for model in EXTRA_SCHEMAS:
            extra = model.model_json_schema(ref_template="#/components/schemas/{model}")
            components.update(extra.pop("$defs", {}))
            components[model.__name__] = extra
        schema["components"]["securitySchemes"] = {"bearer": {"type": "http", "scheme": "bearer"}}
        app.openapi_schema = schema
    return app.openapi_schema
