"""`lvp plan`'s options: one per field of the API's plan request, with help text and the default the service applies
(read from the schema, `PlanOptions`), and the request fields they make. An option left out is not sent."""

import argparse
import json
from pathlib import Path
from typing import Any, get_args

from cli.parser import UsageError
from services.extractor.cli import parse_intrinsics
from shared.errors import InvalidInput
from shared.schemas.common import HandSide, Robot
from shared.schemas.plan import HISTORY_FRAMES, MAX_SAMPLES, PlanOptions

WEBHOOK_EVENTS = ("start", "stage", "completed")
PASSED_AS_GIVEN = ("robot", "seed", "steps", "text_guidance", "history_guidance", "history_frames", "samples") + (
    "hand",
    "table_height",
    "webhook",
)
"""Options whose value is the request field's as it is."""


def _default(field: str, when_unset: str | None = None) -> str:
    value = PlanOptions.model_fields[field].default
    return f"(default: {when_unset or value})"


def add_plan_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("plan options (left out: the service's default, shown)")
    add = group.add_argument
    add("--robot", choices=get_args(Robot), help=f"robot the commands are for; none: no commands {_default('robot')}")
    add("--seed", type=int, metavar="N", help=f"sampling seed, 0..2^32-1 {_default('seed', 'drawn by the gateway')}")
    add("--steps", type=int, metavar="N", help=f"denoising steps per stage, 1..200 {_default('steps')}")
    add(
        "--text-guidance",
        type=float,
        metavar="W",
        help=f"text guidance weight w_text, 0..20 {_default('text_guidance')}",
    )
    add(
        "--history-guidance",
        type=float,
        metavar="W",
        help=f"history guidance weight w_hist, 0..20 {_default('history_guidance')}",
    )
    add(
        "--history-frames",
        type=int,
        choices=HISTORY_FRAMES,
        help=f"frames of the previous stage each stage conditions on {_default('history_frames')}",
    )
    add(
        "--samples",
        type=int,
        choices=range(1, MAX_SAMPLES + 1),
        metavar=f"1..{MAX_SAMPLES}",
        help=f"candidates per stage (best-of-N): each is scored, the best continues the plan {_default('samples')}",
    )
    add(
        "--intrinsics",
        metavar="FX,FY,CX,CY",
        help="pinhole intrinsics of the image, pixels "
        f"{_default('intrinsics', 'a default field of view, the least accurate case')}",
    )
    add(
        "--calibration",
        type=Path,
        metavar="FILE",
        help='camera-to-robot transform, JSON {"rotation": 3x3, "translation": [x, y, z]} (m) '
        f"{_default('calibration', 'placements of the robot profile tried in turn')}",
    )
    add(
        "--depth",
        type=Path,
        metavar="FILE",
        help="the image's depth, 16-bit PNG in millimetres of the image's size: gives the trajectory metric scale "
        "(default: none)",
    )
    add("--hand", choices=get_args(HandSide), help=f"which hand the extractor follows {_default('hand')}")
    add(
        "--table-height",
        type=float,
        metavar="M",
        help=f"table plane height in the robot frame, m {_default('table_height', 'the robot profile')}",
    )
    add("--webhook", metavar="URL", help="http(s) URL the service posts signed status documents to (default: none)")
    add(
        "--webhook-events",
        metavar="EVENTS",
        help=f"comma-separated, of {', '.join(WEBHOOK_EVENTS)}: when the webhook is called (default: completed)",
    )


def read_file(path: Path, what: str) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise UsageError(f"cannot read the {what} {path}: {exc.strerror}") from None


def plan_fields(args: argparse.Namespace) -> dict[str, Any]:
    """The request fields of the options given on the command line; files are checked to be readable JSON here,
    everything else is the service's to judge (its answer names the field and the bad value)."""
    fields: dict[str, Any] = {name: getattr(args, name) for name in PASSED_AS_GIVEN}
    if args.intrinsics is not None:
        try:
            fields["intrinsics"] = parse_intrinsics(args.intrinsics).model_dump()
        except InvalidInput as exc:
            raise UsageError(exc.detail) from None
    if args.calibration is not None:
        try:
            fields["calibration"] = json.loads(read_file(args.calibration, "calibration"))
        except ValueError as exc:
            raise UsageError(f"the calibration {args.calibration} is not JSON: {exc}") from None
    if args.webhook_events is not None:
        events = [event.strip() for event in args.webhook_events.split(",") if event.strip()]
        unknown = [event for event in events if event not in WEBHOOK_EVENTS]
        if unknown or not events:
            raise UsageError(
                f"--webhook-events takes {', '.join(WEBHOOK_EVENTS)} (comma-separated), got {args.webhook_events!r}"
            )
        fields["webhook_events"] = ",".join(events)  # the form field's comma-separated form
    return {name: value for name, value in fields.items() if value is not None}
