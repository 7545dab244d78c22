"""`lvp`: the command line of the Large Video Planner service.

lvp serve                                  the local stack on 127.0.0.1:8000 (Ctrl-C stops it)
lvp demo --out out                         start the stack, run the bundled example, download, stop
lvp plan IMAGE "instruction" [...] --wait --out DIR
lvp status ID
lvp export ID --format mcap|lerobot -o FILE   ROS 2 MCAP, or a LeRobot dataset (tar)
lvp extract VIDEO.mp4 [--intrinsics fx,fy,cx,cy] [--depth D.png] -o trajectory.json   (no service needed)
lvp execute trajectory.json --robot franka_panda -o commands.json                    (no service needed)
lvp convert --model-dir DIR --out DIR          LVP checkpoint -> diffusers-format safetensors folder
"""

import argparse
import importlib
import json
import signal
import sys
import threading
from pathlib import Path

from cli.client import ApiError, Client
from cli.stack import Stack, free_port
from shared.settings import get_settings

EXAMPLE_IMAGE = Path(__file__).resolve().parent.parent / "examples" / "tabletop.png"
EXAMPLE_INSTRUCTION = "pick up the red cup and lift it"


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


def _run_plan(client: Client, image: Path, instructions: list[str], out: Path | None, options: dict) -> int:
    plan = client.submit(image, instructions, **options)
    viewer = f"{str(client.http.base_url).rstrip('/')}/viewer?plan={plan['id']}"
    print(f"lvp: plan {plan['id']} queued; watch it at {viewer}", file=sys.stderr)
    plan = client.wait(plan["id"])
    if out is not None:
        files = client.download(plan, out)
        print(f"lvp: {len(files)} artifacts in {out / plan['id']}", file=sys.stderr)
    if plan["status"] != "succeeded":
        print(json.dumps(plan.get("error"), indent=2), file=sys.stderr)
        return 1
    return 0


def _demo(args: argparse.Namespace) -> int:
    with Stack(port=free_port()) as stack:
        client = Client(stack.url, get_settings().api_key)
        return _run_plan(client, EXAMPLE_IMAGE, [EXAMPLE_INSTRUCTION], Path(args.out), {"robot": "franka_panda"})


def _plan(args: argparse.Namespace) -> int:
    settings = get_settings()
    client = Client(args.url or settings.url, args.key or settings.api_key)
    options = {
        "robot": args.robot,
        "seed": args.seed,
        "steps": args.steps,
        "history_frames": args.history_frames,
        "samples": args.samples,
    }
    if not args.wait:
        plan = client.submit(Path(args.image), args.instruction, **options)
        print(json.dumps(plan, indent=2))
        return 0
    return _run_plan(client, Path(args.image), args.instruction, Path(args.out) if args.out else None, options)


def _status(args: argparse.Namespace) -> int:
    settings = get_settings()
    print(json.dumps(Client(args.url or settings.url, args.key or settings.api_key).plan(args.id), indent=2))
    return 0


def _export(args: argparse.Namespace) -> int:
    settings = get_settings()
    data = Client(args.url or settings.url, args.key or settings.api_key).export(args.id, args.format)
    Path(args.output).write_bytes(data)
    print(f"lvp: {args.format} export of {args.id} in {args.output} ({len(data)} bytes)", file=sys.stderr)
    return 0


# Offline tools of the services, imported only when run so that `lvp plan` never loads torch or Pinocchio.
TOOLS = {
    "extract": ("services.extractor.cli", "hand trajectory from a video, locally"),
    "execute": ("services.executor.cli", "robot commands from a trajectory, locally"),
    "convert": ("services.planner.backends.lvp.convert", "convert the LVP checkpoint for fast loading"),
}


def parser() -> argparse.ArgumentParser:
    root = argparse.ArgumentParser(prog="lvp", description="Large Video Planner service")
    commands = root.add_subparsers(dest="command", required=True)

    serve = commands.add_parser("serve", help="run the local stack in the foreground")
    serve.add_argument("--port", type=int, default=get_settings().port)
    serve.set_defaults(run=_serve)

    demo = commands.add_parser("demo", help="run the bundled example end to end")
    demo.add_argument("--out", default="out")
    demo.set_defaults(run=_demo)

    for name, run, text in (
        ("plan", _plan, "submit a plan"),
        ("status", _status, "show a plan"),
        ("export", _export, "download a plan's commands as ROS 2 MCAP or a LeRobot dataset"),
    ):
        sub = commands.add_parser(name, help=text)
        sub.add_argument("--url", help="gateway URL (default: LVP_URL)")
        sub.add_argument("--key", help="API key (default: LVP_API_KEY)")
        sub.set_defaults(run=run)
        if name == "export":
            sub.add_argument("id")
            sub.add_argument("--format", required=True, choices=["mcap", "lerobot"])
            sub.add_argument("-o", "--output", required=True, help="the file to write")
            continue
        if name == "status":
            sub.add_argument("id")
            continue
        sub.add_argument("image")
        sub.add_argument("instruction", nargs="+", help="one instruction per stage")
        sub.add_argument("--robot", choices=["franka_panda", "g1_inspire", "none"], default="franka_panda")
        sub.add_argument("--seed", type=int)
        sub.add_argument("--steps", type=int)
        sub.add_argument("--history-frames", type=int, choices=[1, 5, 9, 13, 17, 21])
        sub.add_argument(
            "--samples",
            type=int,
            choices=range(1, 9),
            metavar="1..8",
            help="candidates per stage (best-of-N): each is scored, the best continues the plan",
        )
        sub.add_argument("--wait", action="store_true", help="follow the plan with a progress bar until it ends")
        sub.add_argument("--out", help="with --wait: download every artifact into OUT/<plan id>/")

    for name, (_, text) in TOOLS.items():
        commands.add_parser(name, help=text, add_help=False)  # listed in --help; main() hands it its arguments
    return root


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in TOOLS:
        return importlib.import_module(TOOLS[argv[0]][0]).main(argv[1:])
    args = parser().parse_args(argv)
    try:
        return args.run(args)
    except ApiError as exc:
        print(f"lvp: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
