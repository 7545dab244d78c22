"""`lvp extract`: a hand trajectory from any video of a hand, without the service.

    lvp extract VIDEO.mp4 [--intrinsics fx,fy,cx,cy] [--depth D.png] [--hand right] -o trajectory.json

Intrinsics are in pixels of the video's own frames (none: the default field of view of shared.geometry); the depth
map is a 16-bit PNG of the first frame in millimetres. Exit status: 0 written, 1 extraction failed (e.g. no hand
in the video), 2 invalid input.
"""

import argparse
import sys
from pathlib import Path

from pydantic import ValidationError

from shared.errors import InvalidInput, LVPError, StageFailed
from shared.files import write_output
from shared.schemas.common import Intrinsics
from shared.schemas.trajectory import OTHER_HAND_SCORE, HandTrajectory
from shared.settings import get_settings


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("video", type=Path, help="a video file (MP4, or anything FFmpeg reads)")
    parser.add_argument("--intrinsics", help="fx,fy,cx,cy in pixels of the video's frames")
    parser.add_argument("--depth", type=Path, help="first frame's depth, 16-bit PNG in millimetres")
    parser.add_argument("--hand", choices=["right", "left"], default="right")
    parser.add_argument("-o", "--output", default="-", help="trajectory.json path ('-': standard output)")
    return parser


def parse_intrinsics(text: str) -> Intrinsics:
    values = [v for v in text.replace(" ", "").split(",") if v]
    if len(values) != 4:
        raise InvalidInput(f"--intrinsics must be fx,fy,cx,cy (4 numbers), got {text!r}")
    try:
        fx, fy, cx, cy = (float(v) for v in values)
        return Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy)
    except ValidationError as exc:  # before ValueError, which it subclasses
        first = exc.errors(include_url=False)[0]
        raise InvalidInput(f"--intrinsics {text!r}: {first['loc'][0]}: {first['msg']}") from None
    except ValueError:
        raise InvalidInput(f"--intrinsics must be fx,fy,cx,cy (4 numbers), got {text!r}") from None


def _read(path: Path, what: str) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise InvalidInput(f"cannot read the {what} {path}: {exc.strerror}") from None


def summary(doc: HandTrajectory) -> str:
    q, r = doc.quality, doc.retargeting
    assert q is not None and r is not None and doc.camera_motion is not None
    events = ", ".join(f"{e.kind}@{e.frame}" for e in r.gripper.events) or "none"
    line = (
        f"{doc.frame_count} frames at {doc.fps:g} fps, {doc.hand} hand detected in {q.detection_rate:.0%} "
        f"(longest gap {q.longest_gap}) and measured in {q.measured_fraction:.0%}, intrinsics "
        f"{doc.intrinsics_source}, depth "
        f"{'used' if doc.depth_used else 'not used'}, camera motion {doc.camera_motion.score:.2f} px of flow "
        f"({'flagged: ' if doc.camera_motion.flagged else ''}threshold {doc.camera_motion.threshold:.2f}), "
        f"grasp events {events}"
    )
    if q.depth_unused is not None:
        line += f"\nlvp extract: the depth map was not used: {q.depth_unused}"
    if q.handedness_score is not None and q.handedness_score < OTHER_HAND_SCORE:
        other = "left" if doc.hand == "right" else "right"
        line += (
            f"\nlvp extract: MediaPipe took this hand for a {other} hand (mean score {q.handedness_score:.2f} "
            f"for {doc.hand}); if the video shows a {other} hand, run again with --hand {other}"
        )
    return line


def run(args: argparse.Namespace) -> int:
    from services.extractor.pipeline import Extractor

    try:
        video = _read(args.video, "video")
        intrinsics = parse_intrinsics(args.intrinsics) if args.intrinsics else None
        depth = _read(args.depth, "depth map") if args.depth else None
        extractor = Extractor(get_settings().hand_model)
        try:
            doc = extractor.extract(video, intrinsics, "request" if intrinsics else None, depth, args.hand)
        finally:
            extractor.close()
    except StageFailed as exc:
        print(f"lvp extract: {exc.detail}", file=sys.stderr)
        return 1
    except LVPError as exc:
        print(f"lvp extract: {exc.detail}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"lvp extract: {exc}", file=sys.stderr)
        return 2
    write_output(doc.model_dump_json(by_alias=True), args.output)
    print(f"lvp extract: {summary(doc)}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = add_arguments(argparse.ArgumentParser(prog="lvp extract", description=__doc__.splitlines()[0]))
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
