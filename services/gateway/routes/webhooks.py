"""GET /v1/webhook-secret: the secret that signs the caller's webhook deliveries."""

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool

from services.gateway.deps import CallerDep, RedisDep
from services.gateway.routes.resources import ERRORS
from shared.schemas.plan import WebhookSecret
from shared.webhooks import secret_for

router = APIRouter(prefix="/v1", tags=["webhooks"])


@router.get("/webhook-secret", response_model=WebhookSecret, responses=ERRORS)
async def get_webhook_secret(caller: CallerDep, redis: RedisDep) -> WebhookSecret:
    """The Standard Webhooks secret (`whsec_...`) of the caller's API key, created on first use; every webhook
    of the caller's plans is signed with it. Without API keys (anonymous mode), one secret for the deployment."""
    return WebhookSecret(secret=await run_in_threadpool(secret_for, redis, caller.owner))
