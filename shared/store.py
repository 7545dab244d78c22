"""The artifact store: every stage reads and writes its inputs and outputs here, per plan.

Writes are atomic (a temp file in the same folder, then rename), so a reader never sees half a file and a re-run
job overwrites its own outputs in one step. Names are validated before they touch the file system.
"""

import hashlib
import re
import shutil
from pathlib import Path

from shared.errors import InvalidInput, NotFound
from shared.files import write_atomic
from shared.schemas.manifest import ArtifactEntry, Manifest

PLAN_ID = re.compile(r"^[a-z]{2}_[0-9a-z]{26}$")
# Up to five segments: stages/<k>/candidates/<i>/<file> is the deepest artifact.
ARTIFACT_NAME = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}(/[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}){0,4}$")
CONTENT_TYPES = {".json": "application/json", ".mp4": "video/mp4", ".png": "image/png", ".jpg": "image/jpeg"}
MANIFEST = "manifest.json"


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


class LocalStore:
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

    def names(self, plan_id: str) -> list[str]:
        folder = self.root / check_plan_id(plan_id)
        if not folder.is_dir():
            return []
        return sorted(
            str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file() and not p.name.startswith(".tmp-")
        )

    def write_manifest(self, plan_id: str) -> Manifest:
        """Digest every artifact of the plan and store `manifest.json` beside them."""
        entries = []
        for name in self.names(plan_id):
            if name == MANIFEST:
                continue
            data = self.get(plan_id, name)
            entries.append(
                ArtifactEntry(name=name, size=len(data), sha256=hashlib.sha256(data).hexdigest(),
                              content_type=content_type(name))
            )
        manifest = Manifest(plan_id=plan_id, artifacts=entries)
        self.put(plan_id, MANIFEST, manifest.model_dump_json(by_alias=True, indent=2).encode())
        return manifest

    def delete_plan(self, plan_id: str) -> None:
        shutil.rmtree(self.root / check_plan_id(plan_id), ignore_errors=True)

    def plan_ids(self) -> list[str]:
        if not self.root.is_dir():
            return []
        return sorted(p.name for p in self.root.iterdir() if p.is_dir() and PLAN_ID.fullmatch(p.name))


def open_store(url: str) -> LocalStore:
    """The store named by `LVP_STORE`: a folder path (`file://` optional)."""
    if url.startswith("s3://"):
        raise InvalidInput(f"LVP_STORE={url!r}: the S3 store is not implemented yet; use a folder")
    return LocalStore(url.removeprefix("file://"))
