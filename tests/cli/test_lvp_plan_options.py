"""`lvp plan` takes every option of the API, each with its help text and default, and sends them as the API's
fields: the plan the gateway stored carries each value given (a real gateway, no workers: the plan stays queued)."""

import io
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from redis import Redis

from cli.main import parser
from shared.records import PlanRecords
from shared.schemas.plan import PlanOptions
from shared.settings import Settings
from tests.cli.lvp_process import lvp, one_line_error
from tests.conftest import Gateway
from tests.images import scene

CALIBRATION = {"rotation": [[0, 0, 1], [-1, 0, 0], [0, -1, 0]], "translation": [0.5, 0.0, 0.4]}


def plan_parser_actions() -> dict[str, str]:
    """`lvp plan`'s options: each option string with its help text."""
    sub = next(a for a in parser()._actions if a.dest == "command").choices["plan"]  # type: ignore[union-attr]
    return {option: action.help or "" for action in sub._actions for option in action.option_strings}


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    image, depth, calibration = tmp_path / "scene.jpg", tmp_path / "depth.png", tmp_path / "calibration.json"
    image.write_bytes(scene(640, 480))
    buffer = io.BytesIO()
    Image.fromarray(np.full((480, 640), 900, dtype=np.uint16)).save(buffer, format="PNG")
    depth.write_bytes(buffer.getvalue())
    calibration.write_text(json.dumps(CALIBRATION))
    return {"image": image, "depth": depth, "calibration": calibration}


def test_every_field_of_the_api_is_an_option_with_help_and_default() -> None:
    options = plan_parser_actions()
    for field in [*PlanOptions.model_fields, "webhook", "webhook_events"]:
        option = f"--{field.replace('_', '-')}"
        assert option in options, f"lvp plan has no {option} for the API's {field}"
        assert "(default: " in options[option] and len(options[option]) > 20, (option, options[option])


def test_help_shows_every_option_and_its_default() -> None:
    result = lvp("plan", "--help")
    assert result.returncode == 0
    text = " ".join(result.stdout.split())
    for option in ("--intrinsics", "--calibration", "--depth", "--text-guidance", "--history-guidance", "--webhook"):
        assert option in text
    assert "denoising steps per stage, 1..200 (default: 40)" in text
    assert "text guidance weight w_text, 0..20 (default: 2.0)" in text


def test_every_option_reaches_the_plan(gateway: Gateway, files: dict[str, Path]) -> None:
    result = lvp(
        "plan",
        str(files["image"]),
        "pick up the cup",
        "put it in the bowl",
        "--robot",
        "g1_inspire",
        "--seed",
        "7",
        "--steps",
        "12",
        "--text-guidance",
        "3.5",
        "--history-guidance",
        "0.5",
        "--history-frames",
        "5",
        "--samples",
        "2",
        "--intrinsics",
        "600,610,320,240",
        "--calibration",
        str(files["calibration"]),
        "--depth",
        str(files["depth"]),
        "--hand",
        "left",
        "--table-height",
        "-0.05",
        url=gateway.url,
    )
    assert result.returncode == 0, result.stderr
    plan = json.loads(result.stdout)
    assert plan["instructions"] == ["pick up the cup", "put it in the bowl"] and plan["status"] == "queued"
    options = plan["options"]
    assert (options["robot"], options["seed"], options["steps"], options["samples"]) == ("g1_inspire", 7, 12, 2)
    assert (options["text_guidance"], options["history_guidance"], options["history_frames"]) == (3.5, 0.5, 5)
    assert options["intrinsics"] == {"fx": 600, "fy": 610, "cx": 320, "cy": 240}
    assert options["calibration"]["rotation"] == CALIBRATION["rotation"]
    assert (options["hand"], options["table_height"]) == ("left", -0.05)
    assert "depth.png" in plan["links"]  # the depth map was uploaded and stored with the plan


def test_options_left_out_take_the_service_defaults(gateway: Gateway, files: dict[str, Path]) -> None:
    result = lvp("plan", str(files["image"]), "pick up the cup", url=gateway.url)
    assert result.returncode == 0, result.stderr
    options = json.loads(result.stdout)["options"]
    defaults = PlanOptions().model_dump(mode="json")
    assert {k: v for k, v in options.items() if k != "seed"} == {k: v for k, v in defaults.items() if k != "seed"}
    assert isinstance(options["seed"], int)  # drawn by the gateway


def test_webhook_options_reach_the_plan(settings: Settings, redis: Redis, files: dict[str, Path]) -> None:
    # A receiver on loopback: allowed only when private targets are (as the webhook tests allow them).
    with Gateway(settings.model_copy(update={"webhook_allow_private": True})) as gateway:
        result = lvp(
            "plan",
            str(files["image"]),
            "pick up the cup",
            "--webhook",
            "http://127.0.0.1:9/hook",
            "--webhook-events",
            "start, completed",
            url=gateway.url,
        )
    assert result.returncode == 0, result.stderr
    record = PlanRecords(redis).get(json.loads(result.stdout)["id"])
    assert record is not None
    webhook = record.spec.webhook
    assert webhook is not None and (webhook.url, webhook.events) == ("http://127.0.0.1:9/hook", ["start", "completed"])


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--intrinsics", "600,600,320"], ["--intrinsics must be fx,fy,cx,cy", "'600,600,320'"]),
        (["--intrinsics", "0,600,320,240"], ["--intrinsics '0,600,320,240': fx: Input should be greater than 0"]),
        (["--webhook-events", "start,finished"], ["--webhook-events takes start, stage, completed", "finished"]),
        (["--calibration", "MISSING"], ["cannot read the calibration", "No such file"]),
        (["--calibration", "IMAGE"], ["is not JSON"]),
        (["--depth", "MISSING"], ["cannot read the depth map", "No such file"]),
        (["--steps", "many"], ["argument --steps: invalid int value: 'many'"]),
    ],
)
def test_a_bad_option_value_is_a_usage_error(
    gateway: Gateway, files: dict[str, Path], tmp_path: Path, args: list[str], words: list[str]
) -> None:
    paths = {"MISSING": str(tmp_path / "missing"), "IMAGE": str(files["image"])}
    result = lvp("plan", str(files["image"]), "pick up the cup", *[paths.get(a, a) for a in args], url=gateway.url)
    one_line_error(result, 2, "lvp plan: ", *words)


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--steps", "0"], ["HTTP 422", "steps"]),
        (["--intrinsics", "1.5e308,1.5e308,320,240"], ["HTTP 422", "intrinsics"]),  # overflows on the planner frame
        (["--table-height", "nan"], ["HTTP 422", "table_height"]),
    ],
)
def test_a_value_the_service_refuses_is_its_problem_in_one_line(
    gateway: Gateway, files: dict[str, Path], args: list[str], words: list[str]
) -> None:
    result = lvp("plan", str(files["image"]), "pick up the cup", *args, url=gateway.url)
    one_line_error(result, 2, "lvp plan: ", *words)
