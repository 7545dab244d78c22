"""The artifact store and its temporary files: a writer SIGKILLed mid-write leaves its temp file behind, and the
store's listing and manifest skip it (one naming rule, shared.files.TEMP_PREFIX)."""

import signal
import subprocess
import sys
import time
from pathlib import Path

from shared.files import TEMP_PREFIX
from shared.ids import new_id
from shared.store import LocalStore

WRITER = """
import sys
from shared.store import LocalStore
LocalStore(sys.argv[1]).put(sys.argv[2], "video.mp4", bytes(int(sys.argv[3])))
"""


def test_a_writer_killed_mid_write_leaves_nothing_the_manifest_trips_on(tmp_path: Path) -> None:
    store, plan_id = LocalStore(tmp_path / "store"), new_id("pl")
    store.put(plan_id, "input.png", b"png")
    folder = tmp_path / "store" / plan_id
    writer = subprocess.Popen([sys.executable, "-c", WRITER, str(store.root), plan_id, str(256 * 2**20)])
    deadline = time.monotonic() + 60
    while not (leftovers := [p for p in folder.iterdir() if p.name != "input.png"]):
        assert writer.poll() is None and time.monotonic() < deadline, "the writer ended before it was killed"
    writer.send_signal(signal.SIGKILL)
    writer.wait()
    assert not (folder / "video.mp4").exists(), "killed too late: the write had completed"
    assert [p.name.startswith(TEMP_PREFIX) for p in folder.iterdir() if p.name != "input.png"] == [True], leftovers
    assert [a.name for a in store.write_manifest(plan_id).artifacts] == ["input.png"]
    assert store.names(plan_id) == ["input.png", "manifest.json"]
