"""The `lvp` client against the running stack: plan --wait --out downloads every artifact; status prints JSON."""

import json
import subprocess
import sys
from pathlib import Path

from cli.stack import Stack
from shared.video import probe
from tests.conftest import API_KEY
from tests.images import scene


def lvp(*args: str, url: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cli.main", *args, "--url", url, "--key", API_KEY],
        capture_output=True,
        text=True,
        timeout=180,
    )


def test_plan_wait_downloads_every_artifact(stack: Stack, tmp_path: Path) -> None:
    image = tmp_path / "scene.jpg"
    image.write_bytes(scene())
    result = lvp(
        "plan",
        str(image),
        "pick up the cup",
        "put it down",
        "--robot",
        "none",
        "--history-frames",
        "5",
        "--wait",
        "--out",
        str(tmp_path / "out"),
        url=stack.url,
    )
    assert result.returncode == 0, result.stderr
    (folder,) = (tmp_path / "out").iterdir()
    manifest = json.loads((folder / "manifest.json").read_text())
    for entry in manifest["artifacts"]:
        assert (folder / entry["name"]).stat().st_size == entry["size"]
    assert probe((folder / "video.mp4").read_bytes()).frames == 49 + 44
    assert "100%" in result.stderr  # the progress bar reached the end
    assert f"watch it at {stack.url}/viewer?plan={folder.name}" in result.stderr
    status = lvp("status", folder.name, url=stack.url)
    assert status.returncode == 0 and json.loads(status.stdout)["status"] == "succeeded"


def test_unknown_plan_exits_1_with_the_problem(stack: Stack) -> None:
    result = lvp("status", "pl_00000000000000000000000000", url=stack.url)
    assert result.returncode == 1 and "HTTP 404" in result.stderr
