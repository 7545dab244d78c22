"""`lvp --version`, `lvp cancel`, `lvp list`, and Ctrl-C while `lvp plan --wait` follows a plan, against a real
gateway without workers (so a plan stays queued until it is canceled)."""

import json
import signal
import subprocess
import time
from importlib.metadata import version
from pathlib import Path

import pytest

from tests.cli.lvp_process import LVP, lvp, one_line_error
from tests.conftest import API_KEY, Gateway
from tests.images import scene


@pytest.fixture
def image(tmp_path: Path) -> Path:
    path = tmp_path / "scene.jpg"
    path.write_bytes(scene())
    return path


def submitted(image: Path, gateway: Gateway, instruction: str = "pick up the cup") -> str:
    result = lvp("plan", str(image), instruction, url=gateway.url)
    assert result.returncode == 0, result.stderr
    return str(json.loads(result.stdout)["id"])


def test_version() -> None:
    result = lvp("--version")
    assert result.returncode == 0 and result.stdout == f"lvp {version('lvp-service')}\n"


def test_cancel_then_cancel_again(gateway: Gateway, image: Path) -> None:
    plan_id = submitted(image, gateway)
    result = lvp("cancel", plan_id, url=gateway.url)
    assert result.returncode == 0 and f"{plan_id} canceled" in result.stderr, result.stderr
    status = lvp("status", plan_id, url=gateway.url)
    assert json.loads(status.stdout)["status"] == "canceled"
    one_line_error(lvp("cancel", plan_id, url=gateway.url), 1, "HTTP 409 ", "already canceled")


def test_list_pages_through_the_callers_plans(gateway: Gateway, image: Path) -> None:
    older, newer = submitted(image, gateway, "first"), submitted(image, gateway, "second")
    first = lvp("list", "--limit", "1", url=gateway.url)
    assert first.returncode == 0, first.stderr
    assert first.stdout.startswith(newer) and "'second'" in first.stdout and len(first.stdout.splitlines()) == 1
    hint = first.stderr.strip()
    assert hint == f"lvp: more: lvp list --cursor {newer} --url {gateway.url}", hint
    second = lvp("list", "--limit", "1", "--cursor", newer, url=gateway.url)
    assert second.stdout.startswith(older) and "queued" in second.stdout and second.stderr == ""
    page = json.loads(lvp("list", "--json", url=gateway.url).stdout)
    assert [item["id"] for item in page["items"]] == [newer, older]


def test_ctrl_c_while_following_says_the_plan_goes_on_and_how_to_follow_or_cancel_it(
    gateway: Gateway, image: Path
) -> None:
    follower = subprocess.Popen(
        [*LVP, "plan", str(image), "pick up the cup", "--wait", "--url", gateway.url, "--key", API_KEY],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # As from a terminal: a suite started as a background job (`.ci/run &`) has SIGINT ignored, and its
        # children would inherit that, so Python would install no Ctrl-C handler at all.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    assert follower.stderr is not None
    announced = follower.stderr.readline()  # "plan ... queued; watch it at ...", then the progress line
    plan_id = announced.split("plan ", 1)[1].split()[0]
    progress = follower.stderr.readline()
    assert progress.startswith(plan_id) and "queued" in progress, progress
    time.sleep(0.5)
    follower.send_signal(signal.SIGINT)
    out, err = follower.communicate(timeout=30)
    assert follower.returncode == 130, err
    assert "Traceback" not in out + err and "KeyboardInterrupt" not in err, err
    assert f"plan {plan_id} goes on" in err
    assert f"lvp status {plan_id} --wait --url {gateway.url}" in err and f"lvp cancel {plan_id} --url" in err
    assert json.loads(lvp("status", plan_id, url=gateway.url).stdout)["status"] == "queued"  # still there
