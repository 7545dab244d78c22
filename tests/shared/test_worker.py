"""Cleanups of one queue never overlap: the reapers of two workers on a queue, run together on a job abandoned by a
dead worker, each retried it, so it was enqueued twice (16 of 20 tries before the lock) and ran twice."""

import threading

from redis import Redis
from rq import Retry
from rq.registry import StartedJobRegistry

from shared.queue import queue
from shared.settings import Settings
from shared.worker import HeartbeatWorker, reap, worker_context


def abandoned_job(redis: Redis, settings: Settings) -> str:
    """A job started by a worker that then died: its registry entry has expired."""
    extractor = queue("extractor", redis)
    job = extractor.enqueue("os.getpid", retry=Retry(max=2))
    dead = HeartbeatWorker([extractor], worker_context(settings, lambda _: None))
    dead.register_birth()
    extractor.dequeue_any([extractor], None, connection=redis)
    dead.prepare_execution(job)
    dead.prepare_job_execution(job)
    registry = StartedJobRegistry(queue=extractor)
    redis.zadd(registry.key, dict.fromkeys(redis.zrange(registry.key, 0, -1), 1))
    return job.id


def reap_together(worker: HeartbeatWorker, start: threading.Barrier) -> None:
    start.wait()
    reap(worker)


def test_an_abandoned_job_is_retried_once_by_concurrent_reapers(redis: Redis, settings: Settings) -> None:
    for _ in range(5):  # without the lock, all five rounds came out right about once in 3000 tries
        redis.flushdb()
        job_id = abandoned_job(redis, settings)
        extractor = queue("extractor", redis)
        workers = [HeartbeatWorker([extractor], worker_context(settings, lambda _: None)) for _ in "ab"]
        start = threading.Barrier(len(workers))

        threads = [threading.Thread(target=reap_together, args=(w, start)) for w in workers]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        assert [i.decode() for i in redis.lrange(extractor.key, 0, -1)].count(job_id) == 1
