"""The worker context: what a worker process builds once and hands to every job it runs (as arq's `ctx`).

`run_worker` (shared.worker) builds it from the settings: the Redis connection, the plan records on it, the artifact
store and the service's core (the planner backend, the extractor, the executor's loaded robots). Job functions take
it as their first argument and read nothing else process-wide: no settings, no store, no module singletons.
"""

from dataclasses import dataclass
from typing import Generic, TypeVar

from redis import Redis

from shared.records import PlanRecords
from shared.settings import Settings
from shared.store import Store

Core = TypeVar("Core", covariant=True)


@dataclass(frozen=True)
class WorkerContext(Generic[Core]):
    settings: Settings
    redis: Redis
    records: PlanRecords
    store: Store
    core: Core
