"""The artifact store: every stage reads and writes its inputs and outputs here, per plan.

`Store` is what every store does; `open_store` picks one by `LVP_STORE`: a folder (`LocalStore`, the default) or
`s3://bucket/prefix` (shared.s3_store.S3Store), for workers on several hosts.

Writes are atomic (here a temp file in the same folder, then rename; on S3 the PUT itself), so a reader never sees
half a file and a re-run job overwrites its own outputs in one step. Names are validated before they touch the
file system or become keys.

Each plan has a lock (`lock`; here a flock of its folder, on S3 a Redis lock): every write of a job attempt, every
attempt's start and every move of the plan to a terminal status hold it, so that an attempt's check that it is
still the current one (shared.records) holds until its write is done, and two jobs of one plan never rewrite its
manifest at once.
"""

import fcntl
import hashlib
import os
import re
import shutil
from abc import ABC, abstractmethod
from collections.abc import Collection, Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from redis import Redis

from shared.errors import NotFound
from shared.files import is_temporary, out_of_space_as_error, write_atomic
from shared.schemas.manifest import ArtifactEntry, Manifest
from shared.settings import Settings

PLAN_ID = re.compile(r"^[a-z]{2}_[0-9a-z]{26}$")
# Up to five segments: stages/<k>/candidates/<i>/<file> is the deepest artifact.
ARTIFACT_NAME = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}(/[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}){0,4}$")
CONTENT_TYPES = {".json": "application/json", ".mp4": "video/mp4", ".png": "image/png", ".jpg": "image/jpeg"}
MANIFEST = "manifest.json"
MIB = 2**20


def check_plan_id(plan_id: str) -> str:
    if not PLAN_ID.fullmatch(plan_id):
        raise NotFound(f"no plan {plan_id!r}")
    return plan_id


def check_name(name: str) -> str:
    if not ARTIFACT_NAME.fullmatch(name) or ".." in name.split("/"):
        raise NotFound(f"no artifact {name!r}")
    return name


def content_type(name: str) -> str:
    return CONTENT_TYPES.get(Path(name).suffix, "application/octet-stream")


@dataclass(frozen=True)
class ArtifactStat:
    size: int
    modified: float
    """POSIX time of the last write, seconds."""
    etag: str | None = None
    """The store's own entity tag (quoted), where it keeps one; else downloads derive one from size and time."""


class Store(ABC):
    """A plan's artifacts by name. Invalid plan ids and names raise NotFound."""

    @abstractmethod
    def put(self, plan_id: str, name: str, data: bytes) -> None:
        """Write artifact `name` atomically, replacing any before it."""

    @abstractmethod
    def get(self, plan_id: str, name: str) -> bytes: ...

    @abstractmethod
    def exists(self, plan_id: str, name: str) -> bool: ...

    @abstractmethod
    def stat(self, plan_id: str, name: str) -> ArtifactStat: ...

    @abstractmethod
    def read_from(self, plan_id: str, name: str, start: int = 0) -> IO[bytes]:
        """A stream of the artifact from byte `start` on, for downloads; the caller closes it."""

    def download_url(self, plan_id: str, name: str) -> str | None:
        """A URL clients may fetch the artifact from themselves, or None: downloads stream through the gateway."""
        return None

    @abstractmethod
    def names(self, plan_id: str) -> list[str]:
        """The plan's artifacts, sorted."""

    @abstractmethod
    def lock(self, plan_id: str) -> AbstractContextManager[None]:
        """Hold the plan's lock for a block (see the module docstring); it frees itself should its holder die."""

    @abstractmethod
    def free_bytes(self) -> int | None:
        """Space left for artifacts, bytes; None where the store has no such limit."""

    @abstractmethod
    def delete_plan(self, plan_id: str) -> None: ...

    @abstractmethod
    def plan_ids(self) -> list[str]:
        """Every plan with artifacts, sorted."""

    def write_manifest(self, plan_id: str, changed: Collection[str] | None = None) -> Manifest:
        """Digest the plan's artifacts and store `manifest.json` beside them, after them. With `changed`, the names
        just written, every other file keeps its entry from the previous manifest (files it does not list, such
        as one left by a writer killed before it updated the manifest, are digested); without, every file is
        digested."""
        known = {} if changed is None else {e.name: e for e in self._manifest_entries(plan_id)}
        entries = []
        for name in self.names(plan_id):
            if name == MANIFEST:
                continue
            entry = known.get(name)
            if entry is None or name in (changed or ()):
                data = self.get(plan_id, name)
                entry = ArtifactEntry(
                    name=name, size=len(data), sha256=hashlib.sha256(data).hexdigest(), content_type=content_type(name)
                )
            entries.append(entry)
        manifest = Manifest(plan_id=plan_id, artifacts=entries)
        self.put(plan_id, MANIFEST, manifest.model_dump_json(by_alias=True, indent=2).encode())
        return manifest

    def _manifest_entries(self, plan_id: str) -> list[ArtifactEntry]:
        try:
            return Manifest.model_validate_json(self.get(plan_id, MANIFEST)).artifacts
        except NotFound:
            return []

    @staticmethod
    def shortage(free_bytes: int | None, min_free_mb: float) -> str | None:
        """Why a store with `free_bytes` free is too full to take more work (`LVP_STORE_MIN_FREE_MB`), or None."""
        if free_bytes is None or free_bytes >= min_free_mb * MIB:
            return None
        return (
            f"the artifact store has {free_bytes / MIB:.1f} MiB free ({free_bytes} bytes), below "
            f"LVP_STORE_MIN_FREE_MB={min_free_mb:g}"
        )


class LocalStore(Store):
    """Artifacts under `<root>/<plan id>/<name>`."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root).resolve()

    def path(self, plan_id: str, name: str) -> Path:
        """The file's path (it may not exist). Raises NotFound for an invalid id or name."""
        return self.root / check_plan_id(plan_id) / check_name(name)

    def put(self, plan_id: str, name: str, data: bytes) -> None:
        write_atomic(self.path(plan_id, name), data)

    def get(self, plan_id: str, name: str) -> bytes:
        path = self.path(plan_id, name)
        try:
            return path.read_bytes()
        except (FileNotFoundError, IsADirectoryError):
            raise NotFound(f"plan {plan_id} has no artifact {name!r} (yet)") from None

    def exists(self, plan_id: str, name: str) -> bool:
        return self.path(plan_id, name).is_file()

    def stat(self, plan_id: str, name: str) -> ArtifactStat:
        path = self.path(plan_id, name)
        if not path.is_file():
            raise NotFound(f"plan {plan_id} has no artifact {name!r} (yet)")
        stat = path.stat()
        return ArtifactStat(size=stat.st_size, modified=stat.st_mtime)

    def read_from(self, plan_id: str, name: str, start: int = 0) -> IO[bytes]:
        path = self.path(plan_id, name)
        try:
            stream = path.open("rb")
        except (FileNotFoundError, IsADirectoryError):
            raise NotFound(f"plan {plan_id} has no artifact {name!r} (yet)") from None
        stream.seek(start)
        return stream

    def names(self, plan_id: str) -> list[str]:
        folder = self.root / check_plan_id(plan_id)
        if not folder.is_dir():
            return []
        return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file() and not is_temporary(p))

    @contextmanager
    def lock(self, plan_id: str) -> Iterator[None]:
        """Hold the plan's lock: an exclusive flock on its folder, released when the block ends or the holder
        dies. The folder itself, so that taking the lock writes nothing (it must work on a full disk too)."""
        folder = self.root / check_plan_id(plan_id)
        with out_of_space_as_error(folder):
            folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            os.close(fd)

    def free_bytes(self) -> int:
        """Free space of the file system that holds the store, bytes (for the caller, not root's reserve)."""
        folder = self.root
        while not folder.exists():
            folder = folder.parent
        return shutil.disk_usage(folder).free

    def delete_plan(self, plan_id: str) -> None:
        shutil.rmtree(self.root / check_plan_id(plan_id), ignore_errors=True)

    def plan_ids(self) -> list[str]:
        if not self.root.is_dir():
            return []
        return sorted(p.name for p in self.root.iterdir() if p.is_dir() and PLAN_ID.fullmatch(p.name))


def open_store(settings: Settings, redis: Redis) -> Store:
    """The store `LVP_STORE` names: `s3://bucket/prefix` (its plan locks on `redis`), else a folder path
    (`file://` optional)."""
    if settings.store.startswith("s3://"):
        from shared.s3_store import S3Store  # boto3 is imported only by deployments that use it

        return S3Store.from_settings(settings, redis)
    return LocalStore(settings.store.removeprefix("file://"))
