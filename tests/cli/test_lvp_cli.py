"""The `lvp` client against the running stack: plan --wait shows stage k/n and an ETA, ends with the summary of
the trajectory and the commands, and --out downloads every artifact; status prints JSON, status --wait of a
finished plan reports it again; a download that cannot be written fails in one line."""

import json
import re
from pathlib import Path

from cli.stack import Stack
from shared.video import probe
from tests.cli.lvp_process import lvp, one_line_error
from tests.images import scene


def test_plan_wait_downloads_every_artifact(stack: Stack, tmp_path: Path) -> None:
    image = tmp_path / "scene.jpg"
    image.write_bytes(scene())
    result = lvp(
        "plan",
        str(image),
        "pick up the cup",
        "put it down",
        "--robot",
        "franka_panda",
        "--history-frames",
        "5",
        "--seed",  # the stub's hand path follows the seed, and a few leave the Panda short of reach or colliding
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
    assert "planning stage 1/2" in result.stderr and "planning stage 2/2" in result.stderr
    assert re.search(r"running +\S.* ETA \d+(s|m\d\ds)\n", result.stderr), result.stderr
    assert re.search(r"succeeded +done +took \d", result.stderr), result.stderr
    trajectory = json.loads((folder / "trajectory.json").read_text())
    measured = trajectory["quality"]["measured_fraction"]
    assert "lvp: trajectory: 93 frames at 16 fps, right hand detected in" in result.stderr
    assert f"measured in {measured:.0%}" in result.stderr
    commands = json.loads((folder / "commands.json").read_text())
    reached = commands["ik"]["reached_fraction"]
    assert f"lvp: commands: succeeded: {len(commands['points'])} points at " in result.stderr
    assert f"{reached:.1%} of waypoints reached" in result.stderr
    assert f"{commands['collisions']['colliding_points']} colliding points" in result.stderr

    status = lvp("status", folder.name, url=stack.url)
    assert status.returncode == 0 and json.loads(status.stdout)["status"] == "succeeded"
    again = lvp("status", folder.name, "--wait", "--out", str(tmp_path / "again"), url=stack.url)
    assert again.returncode == 0 and "lvp: commands: succeeded" in again.stderr, again.stderr
    assert (tmp_path / "again" / folder.name / "video.mp4").read_bytes() == (folder / "video.mp4").read_bytes()

    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    one_line_error(lvp("download", folder.name, "--out", str(blocker), url=stack.url), 1, "lvp download: ", "a-file")
    one_line_error(
        lvp("export", folder.name, "--format", "mcap", "-o", str(blocker / "x.mcap"), url=stack.url),
        1,
        "lvp export: ",
        "x.mcap",
    )


def test_unknown_plan_exits_1_with_the_problem(stack: Stack) -> None:
    result = lvp("status", "pl_00000000000000000000000000", url=stack.url)
    assert result.returncode == 1 and "HTTP 404" in result.stderr
