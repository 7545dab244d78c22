"""Health checks of the stack's processes, for docker-compose (and anyone watching `lvp serve`):

    lvp healthcheck gateway           /readyz of the gateway on LVP_HOST:LVP_PORT answers 200
    lvp healthcheck worker QUEUE      a worker of QUEUE on this host is registered in Redis and its process is alive

Exit status 0 healthy, 1 not (one line says why). The images run it as `python -m cli.healthcheck ...`: this
module imports only the settings, redis and rq (not the schemas: a check on a busy machine must start in seconds).

A worker is registered while it heartbeats: RQ refreshes its key in Redis (a TTL of RQ's worker TTL) from its
dequeue loop and, while a job runs, from the heartbeat thread of shared.worker; a worker that stops heartbeating
drops out of the registry. "On this host" is the hostname and a live process id: in a container, the container's
own worker (sibling containers on the host network share the hostname, but not the queue).
"""

import argparse
import os
import socket
import sys
import urllib.error
import urllib.request

from redis import Redis
from redis.exceptions import RedisError
from rq import Queue, Worker

from shared.settings import Settings, get_settings

TIMEOUT_S = 3.0
"""Each network call of a check; docker's own timeout for the whole check is longer (docker-compose.yml)."""
WILDCARDS = ("0.0.0.0", "::", "")


def gateway_problem(settings: Settings) -> str | None:
    """Why the gateway is not ready, or None."""
    host = "127.0.0.1" if settings.host in WILDCARDS else settings.host
    url = f"http://{host}:{settings.port}/readyz"
    direct = urllib.request.build_opener(urllib.request.ProxyHandler({}))  # loopback never goes through a proxy
    try:
        with direct.open(url, timeout=TIMEOUT_S):
            return None
    except urllib.error.HTTPError as exc:
        return f"{url} answered {exc.code}: {exc.read(500).decode(errors='replace')}"
    except (urllib.error.URLError, OSError) as exc:
        return f"{url}: {getattr(exc, 'reason', exc)}"


def _alive(pid: int | None) -> bool:
    if pid is None:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: it exists
        return True
    return True


def worker_problem(settings: Settings, queue_name: str) -> str | None:
    """Why no worker of `queue_name` on this host heartbeats, or None."""
    if not settings.redis_url:
        return "LVP_REDIS_URL is not set"
    redis = Redis.from_url(settings.redis_url, socket_connect_timeout=TIMEOUT_S, socket_timeout=TIMEOUT_S)
    hostname = socket.gethostname()
    try:
        workers = Worker.all(connection=redis, queue=Queue(queue_name, connection=redis))
    except RedisError as exc:
        return f"Redis unreachable: {exc}"
    finally:
        redis.close()
    if any(w.hostname == hostname and _alive(w.pid) for w in workers):
        return None
    return f"no worker of queue {queue_name!r} on {hostname} is registered ({len(workers)} on other hosts or dead)"


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("process", choices=["gateway", "worker"], help="what to check")
    parser.add_argument("queue", nargs="?", help="with worker: its queue (planner, extractor, executor, webhooks)")
    return parser


def run(args: argparse.Namespace) -> int:
    if args.process == "worker" and not args.queue:
        print("lvp healthcheck: worker needs its queue (planner, extractor, executor, webhooks)", file=sys.stderr)
        return 2
    settings = get_settings()
    problem = gateway_problem(settings) if args.process == "gateway" else worker_problem(settings, args.queue)
    if problem is not None:
        print(f"lvp healthcheck: {' '.join(problem.split())}", file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    return run(add_arguments(argparse.ArgumentParser(prog="lvp healthcheck", description=__doc__)).parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
