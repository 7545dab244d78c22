"""The `lvp` commands that talk to a gateway: plan, status, cancel, list, download, export.

Each takes the parsed arguments and returns the exit status; errors are raised (UsageError, ClientError, OSError)
and turned into one line by `cli.main`."""

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from cli.client import Client
from cli.options import plan_fields, read_file
from cli.parser import UsageError
from services.executor.cli import summary as commands_summary
from services.extractor.cli import summary as trajectory_summary
from shared.schemas.commands import RobotCommands
from shared.schemas.trajectory import HandTrajectory
from shared.settings import get_settings

INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT), as shells report it."""
SUMMARIES: dict[str, Callable[[dict[str, Any]], str]] = {
    "trajectory": lambda doc: trajectory_summary(HandTrajectory.model_validate(doc)),
    "commands": lambda doc: commands_summary(RobotCommands.model_validate(doc)),
}
"""A plan's documents, by link name, each told in one line as `lvp extract` and `lvp execute` tell them."""


def client(args: argparse.Namespace) -> Client:
    settings = get_settings()
    try:
        return Client(args.url or settings.url, args.key or settings.api_key)
    except ValueError as exc:
        raise UsageError(f"--url: {exc}") from None


def note(text: str) -> None:
    print(f"lvp: {text}", file=sys.stderr)


def _again(args: argparse.Namespace, command: str) -> str:
    """`command` as the user would type it again, with the --url they gave (never their key)."""
    return f"lvp {command}{f' --url {args.url}' if args.url else ''}"


def print_summary(api: Client, plan: dict[str, Any]) -> None:
    """What the plan made, as `lvp extract` and `lvp execute` report it: its trajectory and its commands."""
    for name, summary in SUMMARIES.items():
        document = api.document(plan, name)
        if document is None:
            continue
        try:
            note(f"{name}: {summary(document)}")
        except ValidationError as exc:  # a gateway of another version than this client
            note(f"{name}: not summarised ({exc.error_count()} fields unlike this client's schema)")
    error = plan.get("error")
    if error:
        note(f"{plan['id']} {plan['status']}: {error['title']}: {error.get('detail', '')}")


def report(api: Client, plan: dict[str, Any], out: Path | None) -> int:
    """Summarise a plan that ended, download it into `out`; the exit status: 0 when it succeeded."""
    print_summary(api, plan)
    if out is not None:
        files = api.download(plan, out)
        note(f"{len(files)} artifacts in {out / plan['id']}")
    return 0 if plan["status"] == "succeeded" else 1


def follow_to_end(api: Client, args: argparse.Namespace, plan_id: str, out: Path | None) -> int:
    """Follow a plan with its progress line until it ends, then report it. Ctrl-C stops following, not the plan:
    say so, and how to follow it again or cancel it."""
    try:
        plan = api.wait(plan_id)
    except KeyboardInterrupt:
        follow, stop = _again(args, f"status {plan_id} --wait"), _again(args, f"cancel {plan_id}")
        note(f"stopped following; plan {plan_id} goes on. Follow it again: {follow}; cancel it: {stop}")
        return INTERRUPTED
    return report(api, plan, out)


def _needs_wait(args: argparse.Namespace) -> Path | None:
    if args.out is not None and not args.wait:
        raise UsageError("--out downloads the plan once it ends: give --wait too")
    return Path(args.out) if args.out is not None else None


def plan(args: argparse.Namespace) -> int:
    out = _needs_wait(args)
    image = Path(args.image)
    read_file(image, "image")
    if args.depth is not None:
        read_file(args.depth, "depth map")
    fields = plan_fields(args)
    api = client(args)
    submitted = api.submit(image, args.instruction, depth=args.depth, **fields)
    if not args.wait:
        print(json.dumps(submitted, indent=2))
        return 0
    announce(api, submitted)
    return follow_to_end(api, args, submitted["id"], out)


def announce(api: Client, submitted: dict[str, Any]) -> None:
    note(f"plan {submitted['id']} queued; watch it at {api.url}/viewer?plan={submitted['id']}")


def status(args: argparse.Namespace) -> int:
    out = _needs_wait(args)
    api = client(args)
    if args.wait:
        return follow_to_end(api, args, args.id, out)
    print(json.dumps(api.plan(args.id), indent=2))
    return 0


def cancel(args: argparse.Namespace) -> int:
    canceled = client(args).cancel(args.id)
    note(f"{canceled['id']} {canceled['status']}: queued jobs will not start, a running one stops at its next step")
    return 0


def list_plans(args: argparse.Namespace) -> int:
    page = client(args).plans(limit=args.limit, cursor=args.cursor)
    if args.json:
        print(json.dumps(page, indent=2))
        return 0
    for item in page["items"]:
        instructions = item["instructions"]
        more = f" (+{len(instructions) - 1} more)" if len(instructions) > 1 else ""
        print(
            f"{item['id']}  {item['status']:<9}  {item['phase']:<10}  {item['created_at'][:19].replace('T', ' ')}"
            f"  {instructions[0]!r}{more}"
        )
    if page.get("next_cursor"):
        cursor = page["next_cursor"]
        note(f"more: {_again(args, f'list --cursor {cursor}')}")
    return 0


def download(args: argparse.Namespace) -> int:
    api = client(args)
    out = Path(args.out)
    files = api.download(api.plan(args.id), out)
    note(f"{len(files)} artifacts in {out / args.id}")
    return 0


def export(args: argparse.Namespace) -> int:
    data = client(args).export(args.id, args.format)
    Path(args.output).write_bytes(data)
    note(f"{args.format} export of {args.id} in {args.output} ({len(data)} bytes)")
    return 0
