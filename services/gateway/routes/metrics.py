"""Prometheus metrics of the gateway and of the deployment (services.gateway.metrics); with LVP_METRICS_KEY set,
only for `Authorization: Bearer <that key>` (API keys do not open it)."""

from fastapi import APIRouter, Request
from fastapi.responses import Response
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from services.gateway.deps import SettingsDep
from services.gateway.routes.resources import ERRORS
from shared.errors import Unauthorized
from shared.metrics import authorized

router = APIRouter(tags=["health"])


@router.get(
    "/metrics",
    response_class=Response,
    responses={200: {"content": {CONTENT_TYPE_LATEST: {"schema": {"type": "string"}}}}, 401: ERRORS[401]},
)
def metrics(request: Request, settings: SettingsDep) -> Response:
    """Metrics in the Prometheus text format: requests by route and status with latencies, plans by status, queue
    depths and oldest queued job ages, workers per queue, job retries, lost workers and time-limit failures. Job
    durations and GPU use are on each worker's own port (`LVP_METRICS_PORT`)."""
    if not authorized(request.headers.get("authorization", ""), settings.metrics_key):
        raise Unauthorized("send LVP_METRICS_KEY as `Authorization: Bearer <key>`")
    return Response(generate_latest(request.app.state.metrics.registry), media_type=CONTENT_TYPE_LATEST)
