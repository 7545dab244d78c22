"""`lvp`: the command line of the Large Video Planner service (`lvp --help`, `lvp COMMAND --help`).

Exit status: 0 done, 1 failed (the gateway unreachable, an error answer, a plan that did not succeed), 2 a usage
error (an unknown option, a bad value, a file that cannot be read), 130 interrupted (Ctrl-C). Every error is one
line on stderr.
"""

import argparse
import importlib
import signal
import sys
import threading
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from cli import commands
from cli.client import ApiError, Client, ClientError
from cli.options import add_plan_options
from cli.parser import USAGE_EXIT, Parser, UsageError
from cli.stack import Stack, free_port
from shared.settings import get_settings

EXAMPLE_IMAGE = Path(__file__).resolve().parent.parent / "examples" / "tabletop.png"
EXAMPLE_INSTRUCTION = "pick up the red cup and lift it"
EXAMPLE_SEED = 7
"""The demo's plan seed. The stub planner's hand path follows the seed, and with the Panda's default calibration a
few seeds leave the start of the reach out of the robot's reach (1 of 26 on the example image, 422): the demo, and
scripts/compose_test.sh, which uses the same seed, must show the whole chain succeeding every time."""
INPUT_ERRORS = (400, 413, 415, 422)
"""Answers that mean the request's input was wrong: a usage error, like a bad value caught here."""

# Offline tools, imported only when run so that `lvp plan` never loads torch or Pinocchio.
TOOLS = {
    "extract": ("services.extractor.cli", "hand trajectory from a video, locally (no service)"),
    "execute": ("services.executor.cli", "robot commands from a trajectory, locally (no service)"),
    "convert": ("services.planner.backends.lvp.convert", "convert the LVP checkpoint for fast loading"),
    "healthcheck": (
        "cli.healthcheck",
        "exit 0 when the gateway is ready, or a worker of a queue on this host is alive",
    ),
}


def _serve(args: argparse.Namespace) -> int:
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with Stack(port=args.port) as stack:
        print(f"lvp: serving on {stack.url} (Ctrl-C stops everything)", file=sys.stderr)
        while not stop.wait(0.5):
            if stack.failure is not None:  # a crash loop; the stack restarts any other death itself
                return 1
    return 0


def _demo(args: argparse.Namespace) -> int:
    with Stack(port=free_port()) as stack:
        api = Client(stack.url, get_settings().api_key)
        submitted = api.submit(EXAMPLE_IMAGE, [EXAMPLE_INSTRUCTION], robot="franka_panda", seed=EXAMPLE_SEED)
        commands.announce(api, submitted)
        return commands.report(api, api.wait(submitted["id"]), Path(args.out))


def _version() -> str:
    try:
        return version("lvp-service")
    except PackageNotFoundError:  # run from a checkout that was never installed
        return "unknown (not installed)"


def _remote(commands_: "argparse._SubParsersAction[Parser]", name: str, text: str) -> argparse.ArgumentParser:
    sub = commands_.add_parser(name, help=text, description=text)
    sub.add_argument("--url", help="gateway URL (default: LVP_URL, else http://127.0.0.1:8000)")
    sub.add_argument("--key", help="API key (default: LVP_API_KEY)")
    return sub


def _wait_options(sub: argparse.ArgumentParser, what: str) -> None:
    sub.add_argument("--wait", action="store_true", help=f"follow {what} with a progress line until it ends")
    sub.add_argument("--out", metavar="DIR", help="with --wait: download every artifact into DIR/<plan id>/")


def parser(tool: str | None = None) -> Parser:
    """The whole command line; `tool` names the offline tool about to run, whose options are then loaded."""
    root = Parser(prog="lvp", description="Large Video Planner service: plans, their status and downloads.")
    root.add_argument("--version", action="version", version=f"lvp {_version()}")
    sub = root.add_subparsers(dest="command", required=True, metavar="COMMAND")

    serve = sub.add_parser("serve", help="run the local stack in the foreground (Ctrl-C stops it)")
    serve.add_argument("--port", type=int, default=get_settings().port, help="gateway port (default: LVP_PORT)")
    serve.set_defaults(run=_serve)
    demo = sub.add_parser("demo", help="start the stack, plan the bundled example, download it, stop")
    demo.add_argument("--out", default="out", help="download folder (default: out)")
    demo.set_defaults(run=_demo)

    plan = _remote(sub, "plan", "submit a plan: an image and one instruction per stage")
    plan.add_argument("image", help="PNG, JPEG or WebP")
    plan.add_argument("instruction", nargs="+", help="one instruction per stage (1..8)")
    _wait_options(plan, "the plan")
    add_plan_options(plan)
    plan.set_defaults(run=commands.plan)

    status = _remote(sub, "status", "show a plan's status document (JSON), or follow it with --wait")
    status.add_argument("id", help="plan (pl_...) or extraction (ex_...) id")
    _wait_options(status, "it")
    status.set_defaults(run=commands.status)

    cancel = _remote(sub, "cancel", "cancel a plan: queued jobs never start, a running one stops at its next step")
    cancel.add_argument("id", help="plan (pl_...) or extraction (ex_...) id")
    cancel.set_defaults(run=commands.cancel)

    listing = _remote(sub, "list", "your plans, newest first")
    listing.add_argument("--limit", type=int, default=20, help="plans per page, 1..100 (default: 20)")
    listing.add_argument("--cursor", help="where the page starts: the cursor the previous page printed")
    listing.add_argument("--json", action="store_true", help="print the page as JSON")
    listing.set_defaults(run=commands.list_plans)

    download = _remote(sub, "download", "download every artifact of a plan (its manifest's files)")
    download.add_argument("id", help="plan (pl_...) or extraction (ex_...) id")
    download.add_argument("--out", default="out", metavar="DIR", help="into DIR/<plan id>/ (default: out)")
    download.set_defaults(run=commands.download)

    export = _remote(sub, "export", "download a plan's commands as ROS 2 MCAP or a LeRobot dataset")
    export.add_argument("id", help="plan id")
    export.add_argument("--format", required=True, choices=["mcap", "lerobot"], help="mcap, or lerobot (a tar)")
    export.add_argument("-o", "--output", required=True, help="the file to write")
    export.set_defaults(run=commands.export)

    for name, (module_name, text) in TOOLS.items():
        tool_parser = sub.add_parser(name, help=text, description=text)
        if name == tool:
            module = importlib.import_module(module_name)
            module.add_arguments(tool_parser)
            tool_parser.set_defaults(run=module.run)
    return root


def _fail(args: argparse.Namespace | None, message: str, status: int) -> int:
    prog = f"lvp {args.command}" if args is not None else "lvp"
    print(f"{prog}: {' '.join(message.split())}", file=sys.stderr)  # one line, whatever the message held
    return status


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args: argparse.Namespace | None = None
    try:
        args = parser(argv[0] if argv and argv[0] in TOOLS else None).parse_args(argv)
        return int(args.run(args))
    except UsageError as exc:
        return _fail(args, str(exc), USAGE_EXIT)
    except ApiError as exc:
        return _fail(args, str(exc), USAGE_EXIT if exc.status in INPUT_ERRORS else 1)
    except ClientError as exc:
        return _fail(args, str(exc), 1)
    except OSError as exc:  # writing a download or an export
        where = f" {exc.filename}" if exc.filename else ""
        return _fail(args, f"{exc.strerror or exc}:{where}", 1)
    except KeyboardInterrupt:
        return _fail(args, "interrupted", commands.INTERRUPTED)


if __name__ == "__main__":
    sys.exit(main())
