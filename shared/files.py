"""Atomic file writes: a temp file in the target's folder, flushed, then renamed over the target, so a reader
sees the old file or the new one, never half of one.

Temporary files are named `TEMP_PREFIX` + the target's name + a random suffix. A writer killed mid-write leaves
one behind; `is_temporary` is how every reader of a folder (the artifact store's listing) knows to skip it.
"""

import errno
import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from shared.errors import InsufficientStorage

TEMP_PREFIX = ".tmp-"
OUT_OF_SPACE = (errno.ENOSPC, errno.EDQUOT)


def is_temporary(path: Path) -> bool:
    return path.name.startswith(TEMP_PREFIX)


@contextmanager
def out_of_space_as_error(path: Path) -> Iterator[None]:
    """A full file system (or quota) while writing `path` raises InsufficientStorage; other OSErrors pass."""
    try:
        yield
    except OSError as exc:
        if exc.errno in OUT_OF_SPACE:
            raise InsufficientStorage(f"no space left on the device to write {path.name}") from exc
        raise


def write_atomic(path: Path, data: bytes) -> None:
    """Write `data` to `path` atomically; on any failure `path` is as it was and no temp file stays."""
    with out_of_space_as_error(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f"{TEMP_PREFIX}{path.name}.")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise


def write_output(text: str, output: str) -> None:
    """A CLI's result: to standard output for "-", else atomically to the file `output`."""
    if output == "-":
        sys.stdout.write(text + "\n")
    else:
        write_atomic(Path(output), text.encode())
