"""RQ's scheduler in a thread of the worker process, for the queues whose jobs retry after an interval.

A job retried with `Retry(interval=...)` waits in its queue's ScheduledJobRegistry until a scheduler enqueues it
again. `Worker.work(with_scheduler=True)` runs that scheduler in a forked child; the worker here already runs
threads (heartbeat, reaper) when it forks, so the child could start holding a lock that no thread of it will ever
release, and hang, the worker with it at shutdown, which joins it (seen in the webhook tests). The same loop
in a daemon thread has no such hazard. One scheduler serves a queue at a time (RQ's per-queue lock); another
worker's takes over within a minute of this one's end.
"""

import logging
import threading

from rq.queue import Queue
from rq.scheduler import RQScheduler

log = logging.getLogger("lvp.scheduler")


def _schedule_forever(scheduler: RQScheduler, stop: threading.Event) -> None:
    """RQScheduler.work's loop, less its signal handlers (a thread cannot install them)."""
    scheduler.register_birth()
    while not stop.is_set():
        try:
            if scheduler.should_reacquire_locks:
                scheduler.acquire_locks()  # type: ignore[no-untyped-call]  # rq leaves these unannotated
            scheduler.heartbeat()  # type: ignore[no-untyped-call]
            scheduler.enqueue_scheduled_jobs()  # type: ignore[no-untyped-call]
        except Exception:  # Redis briefly away: the next round catches up
            log.warning("scheduling retried jobs failed", exc_info=True)
        stop.wait(scheduler.interval)
    scheduler.release_locks()  # type: ignore[no-untyped-call]
    scheduler.register_death()


class SchedulerThread:
    """Start with `start()`, stop with `stop()` (which releases the scheduler's locks at once)."""

    def __init__(self, queues: list[Queue]) -> None:
        self.scheduler = RQScheduler(queues, connection=queues[0].connection, serializer=queues[0].serializer)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=_schedule_forever, args=(self.scheduler, self._stop), daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()
