"""shared.video: the encoder gives the same bytes on any machine; frames decode upright as a player shows them and at
a reduced size where a video's frames would not fit the extractor's frame budget, and a video that cannot be reduced
that far is refused."""

import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from services.gateway.videos import MAX_FRAMES, MAX_SIDE
from shared.errors import PayloadTooLarge
from shared.video import FRAME_BUDGET_BYTES, MIN_WORKING_SIDE, decode_frames, encode_mp4, probe, working_size
from tests.extractor.stub_stages import tabletop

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


def _panning_scene() -> np.ndarray:
    scene = cv2.resize(tabletop(), (480, 280), interpolation=cv2.INTER_AREA)[60:220]
    return np.stack([np.roll(scene, 5 * t, axis=1)[:, :256] for t in range(12)])


def test_frames_decode_at_a_reduced_size_by_area_averaging() -> None:
    video = encode_mp4(_panning_scene(), 16.0)
    full = decode_frames(video)
    reduced = decode_frames(video, size=(128, 80))
    assert full.shape == (12, 160, 256, 3) and reduced.shape == (12, 80, 128, 3)
    area = np.stack([cv2.resize(f, (128, 80), interpolation=cv2.INTER_AREA) for f in full])
    # Within a level of OpenCV's area averaging of the full frames (every other pixel: 2.7 levels off).
    assert np.abs(reduced.astype(int) - area).mean() < 1.0
    assert np.array_equal(decode_frames(video, last=3, size=(128, 80)), reduced[-3:])
    assert np.array_equal(decode_frames(video, size=(256, 160)), full)


@pytest.mark.parametrize("turns", [1, 2, 3])
def test_a_video_with_a_display_rotation_decodes_upright(turns: int) -> None:
    """Coded turned clockwise and shown turned back counterclockwise, as a phone records a portrait video."""
    upright = _panning_scene()
    video = encode_mp4(np.ascontiguousarray(np.rot90(upright, -turns, axes=(1, 2))), 16.0, quarter_turns=turns)
    info = probe(video)
    assert (info.width, info.height, info.quarter_turns) == (256, 160, turns)
    assert np.abs(decode_frames(video).astype(int) - upright).mean() < 3.0  # H.264's loss alone: 2 levels
    assert decode_frames(video, size=(128, 80)).shape == (12, 80, 128, 3)


@pytest.mark.parametrize(
    ("width", "height", "frames"), [(1920, 1080, 1800), (3840, 2160, MAX_FRAMES), (832, 480, MAX_FRAMES)]
)
def test_a_video_over_the_frame_budget_is_reduced_with_its_aspect_kept(width: int, height: int, frames: int) -> None:
    reduced = working_size(width, height, frames)
    assert 3 * reduced[0] * reduced[1] * frames <= FRAME_BUDGET_BYTES < 3 * width * height * frames
    assert reduced[0] / reduced[1] == pytest.approx(width / height, rel=0.01)
    assert min(reduced) >= MIN_WORKING_SIDE


def test_a_planner_video_keeps_its_own_size() -> None:
    assert working_size(832, 480, 49 * 8) == (832, 480)


def test_a_video_that_cannot_be_reduced_far_enough_is_too_large() -> None:
    with pytest.raises(PayloadTooLarge, match=r"its 2000 frames of 3840x160 .* at most 1165 frames at this size"):
        working_size(MAX_SIDE, 160, MAX_FRAMES)
