"""Gateway: `python -m services.gateway` serves the API on LVP_HOST:LVP_PORT."""

from services.gateway.app import create_app
from services.gateway.server import serve
from shared.logs import configure
from shared.settings import get_settings

if __name__ == "__main__":
    settings = get_settings()
    configure(settings.log_format, settings.log_level)
    serve(create_app(settings), settings)
