"""Every error of `lvp` is one line on stderr with exit status 2 (the command line is wrong) or 1 (it failed), never a
traceback: typos answered with the nearest option, command or choice, missing files, a wrong or unreachable
--url, the API's problem details, and the same manners for `lvp extract`, `lvp execute` and `lvp export`."""

import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from cli.stack import free_port
from tests.cli.lvp_process import lvp, one_line_error
from tests.conftest import Gateway
from tests.images import scene

UNKNOWN_PLAN = "pl_00000000000000000000000000"


@pytest.fixture
def image(tmp_path: Path) -> Path:
    path = tmp_path / "scene.jpg"
    path.write_bytes(scene())
    return path


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["plna", "x.png", "go"], ["invalid choice: 'plna'", "did you mean 'plan'?"]),
        (["staus", "pl_x"], ["did you mean 'status'?"]),
        (
            ["plan", "x.png", "go", "--seeed", "3"],
            ["lvp plan: unrecognized arguments: --seeed 3", "did you mean --seed?"],
        ),
        (["plan", "x.png", "go", "--text-guidence=2"], ["did you mean --text-guidance?"]),
        (["plan", "x.png", "go", "--robot", "frank_panda"], ["did you mean 'franka_panda'?"]),
        (["plan", "x.png", "go", "--history-frames", "4"], ["invalid choice: 4"]),
        (["plan", "x.png"], ["the following arguments are required: instruction"]),
        (["export", "pl_x", "--formt", "mcap", "-o", "x"], ["lvp export:", "did you mean --format?"]),
        (["export", "pl_x", "--format", "mcp", "-o", "x"], ["did you mean 'mcap'?"]),
        (["extract", "video.mp4", "--intrinsic-s", "1,2,3,4"], ["lvp extract:", "did you mean --intrinsics?"]),
        (["execute", "t.json", "--robot", "franka", "-o", "c.json"], ["lvp execute:", "did you mean 'franka_panda'?"]),
        (["execute", "t.json", "--robot", "franka_panda", "--table-heigth", "0"], ["did you mean --table-height?"]),
    ],
)
def test_a_typo_is_answered_with_the_nearest_spelling(args: list[str], words: list[str]) -> None:
    one_line_error(lvp(*args), 2, *words, "--help")


def test_a_missing_image_is_a_usage_error(tmp_path: Path) -> None:
    result = lvp("plan", str(tmp_path / "missing.png"), "pick up the cup")
    one_line_error(result, 2, "lvp plan: cannot read the image", "missing.png", "No such file or directory")


def test_out_without_wait_is_a_usage_error(image: Path) -> None:
    one_line_error(lvp("plan", str(image), "go", "--out", "dir"), 2, "--out", "--wait")
    one_line_error(lvp("status", UNKNOWN_PLAN, "--out", "dir"), 2, "--out", "--wait")


def test_a_refused_connection_is_one_line(image: Path) -> None:
    url = f"http://127.0.0.1:{free_port()}"  # nothing listens there
    for args in (["plan", str(image), "go"], ["status", UNKNOWN_PLAN], ["list"], ["status", UNKNOWN_PLAN, "--wait"]):
        one_line_error(
            lvp(*args, url=url), 1, f"lvp {args[0]}: cannot reach the gateway at {url}", "Connection refused"
        )


@pytest.mark.parametrize("url", ["127.0.0.1:8000", "ftp://127.0.0.1", "nonsense"])
def test_a_url_that_is_no_http_url_is_a_usage_error(url: str) -> None:
    one_line_error(lvp("status", UNKNOWN_PLAN, url=url), 2, "lvp status: --url", repr(url))


@pytest.fixture
def web_server(tmp_path: Path) -> Iterator[str]:
    """Another web server than the gateway (Python's http.server over a folder with a page at /v1/plans)."""
    (tmp_path / "site" / "v1").mkdir(parents=True)
    (tmp_path / "site" / "v1" / "plans").write_text("<html><body>\n<h1>Welcome</h1>\n</body></html>\n")
    port = free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "http.server", str(port), "--bind", "127.0.0.1", "--directory", str(tmp_path / "site")],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            httpx.get(url, timeout=1)
            break
        except httpx.TransportError:
            time.sleep(0.1)
    yield url
    server.terminate()
    server.wait(10)


def test_a_url_of_another_web_server_is_one_line(web_server: str) -> None:
    one_line_error(lvp("list", url=web_server), 1, "lvp list: GET", "did not answer a JSON document")
    one_line_error(lvp("status", UNKNOWN_PLAN, url=web_server), 1, "lvp status: HTTP 404 ")


def test_problem_details_are_printed_as_title_and_detail(gateway: Gateway, image: Path) -> None:
    one_line_error(lvp("status", UNKNOWN_PLAN, url=gateway.url), 1, "HTTP 404 Not found: ", UNKNOWN_PLAN)
    one_line_error(lvp("cancel", UNKNOWN_PLAN, url=gateway.url), 1, "lvp cancel: HTTP 404 Not found: ")
    one_line_error(lvp("download", UNKNOWN_PLAN, url=gateway.url), 1, "lvp download: HTTP 404 Not found: ")
    one_line_error(
        lvp("export", UNKNOWN_PLAN, "--format", "mcap", "-o", "x.mcap", url=gateway.url), 1, "HTTP 404 Not found: "
    )
    one_line_error(lvp("status", UNKNOWN_PLAN, url=gateway.url, key="wrong-key"), 1, "HTTP 401 ")
    one_line_error(lvp("plan", str(image), " ", url=gateway.url), 2, "HTTP 422 ", "instruction")


def test_a_plan_without_a_manifest_yet_is_not_downloaded(gateway: Gateway, image: Path) -> None:
    plan = lvp("plan", str(image), "go", url=gateway.url)  # no workers: it stays queued
    plan_id = plan.stdout.split('"id": "')[1].split('"')[0]
    one_line_error(lvp("download", plan_id, url=gateway.url), 1, "lvp download: HTTP 404", "manifest.json")


def test_the_offline_tools_say_what_is_missing_in_one_line(tmp_path: Path) -> None:
    one_line_error(lvp("extract", str(tmp_path / "none.mp4")), 2, "lvp extract: cannot read the video")
    one_line_error(
        lvp("execute", str(tmp_path / "none.json"), "--robot", "franka_panda"), 2, "lvp execute: ", "none.json"
    )
