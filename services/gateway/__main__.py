"""Gateway: `python -m services.gateway` serves the API on LVP_HOST:LVP_PORT."""

import uvicorn

from services.gateway.app import create_app
from shared.settings import get_settings

SHUTDOWN_S = 5
"""How long a stopping gateway lets open requests finish; status event streams would otherwise hold it forever."""

if __name__ == "__main__":
    settings = get_settings()
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level="warning",
                access_log=False, timeout_graceful_shutdown=SHUTDOWN_S)
