"""A full artifact store, on a real small file system (a tmpfs mounted by the test): the running plan fails once
with `insufficient-storage` (not retried, no partial file left), /readyz reports the store's free space and is
unready below LVP_STORE_MIN_FREE_MB, and POST answers 507 naming the storage."""

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from cli.stack import SERVICES
from shared.files import TEMP_PREFIX
from shared.settings import Settings
from tests.conftest import API_KEY, Gateway, settings_env
from tests.images import scene
from tests.test_plans_e2e import submit, wait

SIZE_MB = 8
LEFT_BYTES = 64 * 1024


@pytest.fixture
def small_fs(tmp_path: Path) -> Iterator[Path]:
    mount = tmp_path / "fs"
    mount.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={SIZE_MB}m", "tmpfs", str(mount)],
        check=False,
        capture_output=True,
        text=True,
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root or CAP_SYS_ADMIN): {mounted.stderr.strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=True)


def fill(folder: Path, leave: int) -> None:
    """Fill the file system of `folder` until only `leave` bytes are free."""
    with open(folder / "filler", "wb") as filler:
        while (free := os.statvfs(folder).f_bavail * os.statvfs(folder).f_frsize) > leave:
            filler.write(bytes(min(free - leave, 2**20)))
            filler.flush()


def test_a_full_store_fails_the_plan_once_and_turns_submissions_away(settings: Settings, small_fs: Path) -> None:
    settings = settings.model_copy(
        update={"store": str(small_fs / "artifacts"), "store_min_free_mb": 1, "job_retries": 2}
    )
    with (
        Gateway(settings) as gateway,
        httpx.Client(base_url=gateway.url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=30) as client,
    ):
        plan = submit(client, ["pick up the cup"], robot="none")
        fill(small_fs, leave=LEFT_BYTES)

        ready = client.get("/readyz")
        assert ready.status_code == 503 and "the artifact store has 0.1 MiB free" in ready.json()["detail"], ready.text
        refused = client.post(
            "/v1/plans",
            files=[("image", ("scene.jpg", scene(), "image/jpeg")), ("instruction", (None, "pick up the cup"))],
        )
        assert refused.status_code == 507, refused.text
        assert refused.json()["type"] == "/problems/insufficient-storage"
        assert "LVP_STORE_MIN_FREE_MB" in refused.json()["detail"]

        env = {**os.environ, **settings_env(settings)}
        planner = subprocess.Popen([sys.executable, "-m", SERVICES["planner"]], env=env)
        try:
            done = wait(client, plan["id"], timeout_s=120)
        finally:
            planner.kill()
            planner.wait()
        assert done["status"] == "failed" and done["error"]["type"] == "/problems/insufficient-storage", done
        assert done["error"]["status"] == 507 and done["stages"][0]["attempts"] == 1, done
        folder = small_fs / "artifacts" / plan["id"]
        assert not [p for p in folder.rglob("*") if p.name.startswith(TEMP_PREFIX)]

        (small_fs / "filler").unlink()
        assert "artifact store" not in client.get("/readyz").json().get("detail", "")
