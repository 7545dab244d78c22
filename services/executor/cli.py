"""`lvp execute`: robot commands from a hand trajectory file, without the service.

    lvp execute trajectory.json --robot franka_panda [--calibration calib.json] [--initial-q Q1 ... Q7]
                [--min-reached-fraction 0.9] [--table-height 0.0] -o commands.json

Exit status: 0 succeeded, 1 the plan failed (the commands document, status "failed", is still written),
2 invalid input. Mount it in another parser with `add_arguments` and `run`, or call `main(argv)`.
"""

import argparse
import json
import sys
from pathlib import Path

from pydantic import ValidationError

from shared.errors import FieldErrors, InvalidInput, LVPError
from shared.files import write_output
from shared.schemas.commands import RobotCommands


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("trajectory", type=Path, help="an lvp.hand_trajectory/v1 JSON file")
    parser.add_argument("--robot", required=True, choices=["franka_panda", "g1_inspire"])
    parser.add_argument("--calibration", type=Path, help='JSON {"rotation": 3x3, "translation": [x, y, z]} (m)')
    parser.add_argument(
        "--initial-q", nargs="+", metavar="Q", help="current joint positions, rad (space- or comma-separated)"
    )
    parser.add_argument("--min-reached-fraction", type=float, default=0.9)
    parser.add_argument(
        "--table-height", type=float, help="table plane height in the robot frame, m (default: the robot profile's)"
    )
    parser.add_argument("-o", "--output", default="-", help="commands.json path ('-': standard output)")
    return parser


def _floats(values: list[str]) -> list[float]:
    return [float(v) for item in values for v in item.replace(",", " ").split()]


def _json(path: Path) -> object:
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InvalidInput(f"{path} is not JSON ({exc})") from None


def summary(commands: RobotCommands) -> str:
    return (
        f"{commands.status}: {len(commands.points)} points at {commands.control_hz:g} Hz over "
        f"{commands.limits.duration:.2f} s, {commands.ik.reached_fraction:.1%} of waypoints reached, peak "
        f"{commands.limits.peak_velocity_fraction:.0%} of velocity and "
        f"{commands.limits.peak_acceleration_fraction:.0%} of acceleration limits, "
        f"{commands.collisions.colliding_points} colliding points "
        f"(closest {commands.collisions.min_distance * 1000:.0f} mm)"
    )


def run(args: argparse.Namespace) -> int:
    # Pinocchio loads only when a command actually executes, not for `lvp --help`.
    from services.executor.errors import ExecutionFailed
    from services.executor.execute import execute
    from shared.schemas.commands import ExecutionRequest

    try:
        request = ExecutionRequest.model_validate(
            {
                "trajectory": _json(args.trajectory),
                "robot": args.robot,
                "calibration": _json(args.calibration) if args.calibration else None,
                "initial_q": _floats(args.initial_q) if args.initial_q else None,
                "min_reached_fraction": args.min_reached_fraction,
                "table_height": args.table_height,
            }
        )
        commands = execute(request)
    except ExecutionFailed as exc:
        write_output(exc.commands.model_dump_json(by_alias=True, indent=2), args.output)
        print(f"lvp execute: {summary(exc.commands)}\nlvp execute: {exc.detail}", file=sys.stderr)
        return 1
    except ValidationError as exc:
        print(f"lvp execute: {FieldErrors.of(exc.errors(include_url=False), root='request').detail}", file=sys.stderr)
        return 2
    except (OSError, ValueError, LVPError) as exc:
        print(f"lvp execute: {getattr(exc, 'detail', None) or exc}", file=sys.stderr)
        return 2
    write_output(commands.model_dump_json(by_alias=True, indent=2), args.output)
    print(f"lvp execute: {summary(commands)}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = add_arguments(argparse.ArgumentParser(prog="lvp execute", description=__doc__.split("\n\n")[0]))
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
