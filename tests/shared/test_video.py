"""shared.video's encoder: the same frames give the same bytes on any machine."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ENCODE = """
import hashlib, os, sys
import numpy as np
os.sched_setaffinity(0, {int(c) for c in sys.argv[1].split(",")})
from shared.video import encode_mp4
rng = np.random.default_rng(0)
scene = rng.integers(0, 256, (160, 480, 3), dtype=np.uint8)
frames = np.stack([np.roll(scene, 7 * t, axis=1)[:, :256] for t in range(24)])
sys.stdout.write(hashlib.sha256(encode_mp4(frames, 16.0)).hexdigest())
"""


def _encoded_on(cores: str) -> str:
    done = subprocess.run([sys.executable, "-c", ENCODE, cores], capture_output=True, text=True, check=True, cwd=ROOT)
    return done.stdout


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two cores to compare one with two")
def test_a_video_is_the_same_bytes_whether_the_encoder_may_use_one_core_or_two() -> None:
    first, second = sorted(os.sched_getaffinity(0))[:2]
    assert _encoded_on(str(first)) == _encoded_on(f"{first},{second}")
