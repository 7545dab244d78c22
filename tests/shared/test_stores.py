"""Every store behaves the same: the local folder and S3 (on radosgw, tests/s3.py) pass the same tests.

Reads and writes by name, atomic publishing (a writer killed mid-upload leaves nothing listed), multipart uploads,
the sha256 manifest, streamed reads from an offset, the retention sweep by prefix, and the plan lock, which must
exclude holders in other processes and free itself when its holder dies."""

import hashlib
import multiprocessing
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import pytest
from redis import Redis

from shared.errors import NotFound
from shared.files import TEMP_PREFIX
from shared.ids import new_id
from shared.records import PlanRecords
from shared.retention import sweep
from shared.s3_store import S3Store
from shared.schemas.manifest import Manifest
from shared.settings import Settings
from shared.store import MANIFEST, LocalStore, Store, open_store
from tests.s3 import s3_settings
from tests.shared.test_retention import make_plan

MIB = 2**20


@pytest.fixture(params=["local", "s3"])
def store_settings(request: pytest.FixtureRequest, settings: Settings) -> Settings:
    if request.param == "local":
        return settings
    return s3_settings(settings, s3_part_size_mb=5, s3_lock_ttl_s=3)


@pytest.fixture
def store(store_settings: Settings, redis: Redis) -> Iterator[Store]:
    store = open_store(store_settings, redis)
    yield store
    for plan_id in store.plan_ids():
        store.delete_plan(plan_id)


def test_artifacts_round_trip_by_name(store: Store) -> None:
    plan_id = new_id("pl")
    assert store.names(plan_id) == [] and not store.exists(plan_id, "video.mp4")
    with pytest.raises(NotFound):
        store.get(plan_id, "video.mp4")
    store.put(plan_id, "stages/1/candidates/2/video.mp4", b"candidate")
    store.put(plan_id, "video.mp4", b"first")
    store.put(plan_id, "video.mp4", b"second")
    store.put(plan_id, "empty.json", b"")
    assert store.get(plan_id, "video.mp4") == b"second" and store.get(plan_id, "empty.json") == b""
    assert store.names(plan_id) == ["empty.json", "stages/1/candidates/2/video.mp4", "video.mp4"]
    assert store.stat(plan_id, "video.mp4").size == 6
    for bad in ("../x", "a//b", "/abs", ".hidden/../x"):
        with pytest.raises(NotFound):
            store.put(plan_id, bad, b"x")
    with pytest.raises(NotFound):
        store.names("not-a-plan")


def test_a_large_artifact_uploads_in_parts_and_reads_back_from_any_offset(store: Store) -> None:
    plan_id = new_id("pl")
    data = os.urandom(12 * MIB + 123)
    store.put(plan_id, "video.mp4", data)
    assert store.get(plan_id, "video.mp4") == data
    if isinstance(store, S3Store):  # a multipart object's ETag counts its parts: 5 + 5 + 2 MiB
        assert store.stat(plan_id, "video.mp4").etag == f'"{multipart_etag(data, 5 * MIB)}"'
    for start in (0, 1, 5 * MIB + 7, len(data) - 1):
        with store.read_from(plan_id, "video.mp4", start) as stream:
            assert stream.read(1000) == data[start : start + 1000]
    with store.read_from(plan_id, "video.mp4", 0) as stream:
        assert read_all(stream) == data


def multipart_etag(data: bytes, part: int) -> str:
    digests = b"".join(hashlib.md5(data[i : i + part]).digest() for i in range(0, len(data), part))
    return f"{hashlib.md5(digests).hexdigest()}-{-(-len(data) // part)}"


def read_all(stream: object) -> bytes:
    chunks = []
    while chunk := stream.read(MIB):  # type: ignore[attr-defined]
        chunks.append(chunk)
    return b"".join(chunks)


def test_the_manifest_lists_every_artifact_with_its_sha256(store: Store) -> None:
    plan_id = new_id("pl")
    files = {"input.png": b"png", "stages/1/video.mp4": os.urandom(1000), "trajectory.json": b"{}"}
    for name, data in files.items():
        store.put(plan_id, name, data)
    manifest = store.write_manifest(plan_id)
    assert {a.name: a.sha256 for a in manifest.artifacts} == {
        n: hashlib.sha256(d).hexdigest() for n, d in files.items()
    }
    assert {a.name: a.size for a in manifest.artifacts} == {n: len(d) for n, d in files.items()}
    assert Manifest.model_validate_json(store.get(plan_id, MANIFEST)) == manifest
    # Only the changed file is digested again; the others keep their entries.
    store.put(plan_id, "trajectory.json", b'{"a": 1}')
    again = store.write_manifest(plan_id, changed=["trajectory.json"])
    assert {a.name: a.sha256 for a in again.artifacts}["trajectory.json"] == hashlib.sha256(b'{"a": 1}').hexdigest()
    assert store.names(plan_id) == sorted([*files, MANIFEST])


WRITER = """
import sys
from redis import Redis
from shared.settings import Settings
from shared.store import open_store
settings = Settings.model_validate_json(sys.argv[1])
open_store(settings, Redis.from_url(settings.redis_url)).put(sys.argv[2], "video.mp4", bytes(int(sys.argv[3])))
"""


def test_a_writer_killed_mid_upload_leaves_nothing_listed(store: Store, store_settings: Settings) -> None:
    plan_id = new_id("pl")
    store.put(plan_id, "input.png", b"png")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    writer = subprocess.Popen(
        [sys.executable, "-c", WRITER, store_settings.model_dump_json(), plan_id, str(256 * MIB)], env=env
    )
    deadline = time.monotonic() + 60
    while not upload_started(store, plan_id):
        assert writer.poll() is None and time.monotonic() < deadline, "the writer ended before it was killed"
        time.sleep(0.01)
    writer.send_signal(signal.SIGKILL)
    writer.wait()
    assert not store.exists(plan_id, "video.mp4"), "killed too late: the upload had completed"
    assert [a.name for a in store.write_manifest(plan_id).artifacts] == ["input.png"]
    assert store.names(plan_id) == ["input.png", MANIFEST]


def upload_started(store: Store, plan_id: str) -> bool:
    """A temporary file beside the plan's others; on S3, a multipart upload begun under the plan's prefix."""
    if isinstance(store, S3Store):
        uploads = store.client.list_multipart_uploads(Bucket=store.bucket, Prefix=store.key(plan_id, "video.mp4"))
        return bool(uploads.get("Uploads"))
    assert isinstance(store, LocalStore)
    folder = store.root / plan_id
    return any(p.name.startswith(TEMP_PREFIX) for p in folder.iterdir())


def test_the_sweep_removes_old_plans_by_prefix(store: Store, redis: Redis) -> None:
    records = PlanRecords(redis, ttl_s=30 * 86400)
    old, young = new_id("pl"), new_id("pl")
    make_plan(records, store, old)
    store.put(old, "stages/1/video.mp4", b"v")
    make_plan(records, store, young)
    assert store.plan_ids() == sorted([old, young])
    cutoff = datetime.now(UTC) + timedelta(days=30)
    assert sweep(store, records, days=30, now=cutoff - timedelta(seconds=1)) == []
    assert sorted(sweep(store, records, days=30, now=cutoff + timedelta(minutes=1))) == sorted([old, young])
    assert store.plan_ids() == [] and store.names(old) == [] and records.get(old) is None


def hold(settings_json: str, plan_id: str, held: Any, seconds: float) -> None:
    settings = Settings.model_validate_json(settings_json)
    store = open_store(settings, Redis.from_url(settings.redis_url or ""))
    with store.lock(plan_id):
        held.set()
        time.sleep(seconds)


def test_the_lock_excludes_other_processes_and_frees_itself_when_its_holder_dies(
    store: Store, store_settings: Settings
) -> None:
    plan_id = new_id("pl")
    spawn = multiprocessing.get_context("spawn")
    held = spawn.Event()
    holder = spawn.Process(target=hold, args=(store_settings.model_dump_json(), plan_id, held, 60))
    holder.start()
    assert held.wait(30)
    taken = threading.Event()

    def take() -> None:
        with store.lock(plan_id):
            taken.set()

    waiter = threading.Thread(target=take, daemon=True)
    waiter.start()
    assert not taken.wait(1.5), "the lock was taken while another process held it"
    assert holder.pid is not None
    os.kill(holder.pid, signal.SIGKILL)
    holder.join()
    # A flock goes with its holder; the Redis lock expires after its TTL (3 s here).
    assert taken.wait(10), "the lock stayed held after its holder died"
    waiter.join()


def test_the_lock_outlasts_its_ttl_while_its_holder_lives(store: Store) -> None:
    plan_id = new_id("pl")
    order = []

    def second() -> None:
        with store.lock(plan_id):
            order.append("second")

    with store.lock(plan_id):
        thread = threading.Thread(target=second)
        thread.start()
        time.sleep(4.5)  # past the S3 store's 3 s TTL: its keeper must have extended it
        order.append("first")
    thread.join()
    assert order == ["first", "second"]


def test_a_folder_is_the_default_store(settings: Settings, redis: Redis) -> None:
    default = settings.model_copy(update={"store": Settings.model_fields["store"].default})
    assert isinstance(open_store(default, redis), LocalStore)
