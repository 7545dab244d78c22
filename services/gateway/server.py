"""How the gateway is served: uvicorn with the guarded connection protocol (services.gateway.protocol), and
enough file descriptors for LVP_MAX_CONNECTIONS that the process refuses connections instead of running out."""

import logging
import resource

import uvicorn
from fastapi import FastAPI

from services.gateway.protocol import Limits, guarded_protocol
from shared.settings import Settings

log = logging.getLogger("lvp.gateway")

SHUTDOWN_S = 5
"""How long a stopping gateway lets open requests finish; status event streams would otherwise hold it forever."""
KEEP_ALIVE_S = 5
"""An idle kept-alive connection is closed after this many seconds."""
SPARE_DESCRIPTORS = 256
"""Descriptors beyond the connections: Redis pools, the store's files, the listening socket, logs."""


def config(app: FastAPI, settings: Settings, **overrides: object) -> uvicorn.Config:
    options: dict[str, object] = {
        "host": settings.host,
        "port": settings.port,
        "http": guarded_protocol(Limits.of(settings)),
        "timeout_keep_alive": KEEP_ALIVE_S,
        "timeout_graceful_shutdown": SHUTDOWN_S,
        "log_level": "warning",
        "log_config": None,  # uvicorn's records go to the root logger, in LVP_LOG_FORMAT (shared.logs)
        "access_log": False,  # services.gateway.access_log writes one line per request
        **overrides,
    }
    return uvicorn.Config(app, **options)  # type: ignore[arg-type]


def raise_descriptor_limit(settings: Settings) -> None:
    """Raise the soft limit on open files to what LVP_MAX_CONNECTIONS needs (up to the hard limit), and warn when
    even that is too low: beyond it, accept() fails and clients hang instead of getting their 503."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    needed = settings.max_connections + SPARE_DESCRIPTORS
    if soft != resource.RLIM_INFINITY and soft < needed:
        target = needed if hard == resource.RLIM_INFINITY else min(needed, hard)
        resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
        if target < needed:
            log.warning(
                "open-file limit %d is below LVP_MAX_CONNECTIONS + %d = %d; lower LVP_MAX_CONNECTIONS",
                target,
                SPARE_DESCRIPTORS,
                needed,
            )


def serve(app: FastAPI, settings: Settings) -> None:
    raise_descriptor_limit(settings)
    uvicorn.Server(config(app, settings)).run()
