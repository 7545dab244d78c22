"""The extractor's memory on a long, large video: `lvp extract` on a minute of 1080p at 30 fps (1800 frames, 11 GB
decoded at its own size), run as a child process. Prints the child's peak resident memory and wall time, the size
the frames were decoded at (shared.video.working_size) and the frame budget they had to fit.

Goal: the peak within the frame budget (2 GiB) plus 1.5 GiB for MediaPipe, the hand model and the tracking, so
that an extractor worker runs any video the gateway accepts (at most 2000 frames, 3840 pixels a side) in a few GB.
The video is one frame of a stub stage, enlarged, held for the whole minute: what is measured is the frames'
memory, which does not depend on what they show.

    python bench/bench_extractor_memory.py [--frames 1800]
"""

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from shared.video import FRAME_BUDGET_BYTES, decode_frames, encode_mp4, working_size
from tests.extractor.stub_stages import make_stages

WIDTH, HEIGHT, FPS = 1920, 1080, 30.0
OVERHEAD_BYTES = 3 * 2**29
"""1.5 GiB beside the frames."""


def main(frames: int) -> None:
    stage = make_stages(0, with_release=False)[0]
    frame = cv2.resize(decode_frames(stage.video)[24], (WIDTH, HEIGHT), interpolation=cv2.INTER_CUBIC)
    video = encode_mp4(np.broadcast_to(frame, (frames, HEIGHT, WIDTH, 3)), FPS)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "long.mp4"
        path.write_bytes(video)
        started = time.perf_counter()
        done = subprocess.run(
            [
                sys.executable,
                "-c",
                "import sys; from cli.main import main; sys.exit(main())",
                "extract",
                str(path),
                "-o",
                str(Path(folder) / "trajectory.json"),
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
        )
        wall = time.perf_counter() - started
    if done.returncode != 0:
        sys.exit(f"lvp extract failed ({done.returncode}): {done.stderr.strip().splitlines()[-1]}")
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024
    reduced = working_size(WIDTH, HEIGHT, frames)
    own_gb = 3 * WIDTH * HEIGHT * frames / 1e9
    print(
        f"lvp extract on {frames} frames of {WIDTH}x{HEIGHT} at {FPS:g} fps ({own_gb:.1f} GB decoded at its own size):"
    )
    frames_gib, budget_gib = 3 * reduced[0] * reduced[1] * frames / 2**30, FRAME_BUDGET_BYTES / 2**30
    print(f"  decoded at {reduced[0]}x{reduced[1]}: {frames_gib:.2f} GiB of frames, budget {budget_gib:.1f} GiB")
    goal = (FRAME_BUDGET_BYTES + OVERHEAD_BYTES) / 2**30
    print(f"  peak resident memory {peak / 2**30:.2f} GiB (goal <= {goal:.1f} GiB)")
    print(f"  wall time {wall:.1f} s ({frames / wall:.0f} frames/s, the model's loading included)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1800)
    main(parser.parse_args().frames)
