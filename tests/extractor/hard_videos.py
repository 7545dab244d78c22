"""Videos that broke or weakened the extractor, made from stub planner stages for the end-to-end and command-line
tests: a blank background, a hand MediaPipe labels as the other side, a hand that leaves the frame and comes back
(issue 10); a video of one frame and one at 2000 frames/s (both crashed the extraction: one frame has no speed to
take, and MediaPipe wants a new millisecond for every frame). Every one is also a still camera."""

from dataclasses import dataclass

import numpy as np

from services.planner.backends.base import StageInput
from services.planner.backends.stub.backend import StubBackend
from shared.geometry import default_intrinsics
from shared.schemas.common import Intrinsics
from shared.video import encode_mp4
from tests.extractor.stub_stages import tabletop

FPS = 16.0
INTRINSICS = default_intrinsics(832, 480)
AWAY = range(14, 26)
"""Frames of the leaving video in which the hand is out of the frame."""


@dataclass(frozen=True)
class HardVideo:
    name: str
    video: bytes
    """H.264 MP4, 832x480, at FPS unless its name gives another rate."""
    away: frozenset[int]
    """Frames without the hand."""


def _stage(image: np.ndarray, seed: int) -> np.ndarray:
    """The frames (T, 480, 832, 3) of the stub's reach-grasp-lift over `image` (832x480 RGB), still camera."""
    return (
        StubBackend()
        .generate(
            StageInput(
                stage=1,
                num_stages=1,
                instruction="pick it up",
                image=image,
                history=None,
                seed=seed,
                steps=1,
                text_guidance=0.0,
                history_guidance=0.0,
                intrinsics=Intrinsics(**INTRINSICS),
            ),
            lambda fraction: None,
        )
        .frames
    )


def blank_background() -> HardVideo:
    """The hand over a uniform grey wall: no background feature to track the camera with."""
    return HardVideo("blank background", encode_mp4(_stage(np.full((480, 832, 3), 170, np.uint8), 3), FPS), frozenset())


def mirrored() -> HardVideo:
    """A right hand's video mirrored left to right: every frame looks like (and MediaPipe labels it) a left hand,
    while the user asks for `hand=right`. A model of either hand can explain a mirrored hand's keypoints (the
    mirror image of a palm seen from the front is the palm seen from the back)."""
    return HardVideo("mirrored", encode_mp4(np.ascontiguousarray(_stage(tabletop(), 4)[:, :, ::-1]), FPS), frozenset())


def leaving() -> HardVideo:
    """The hand leaves the frame for AWAY (the frames show the bare table) and comes back."""
    frames = _stage(tabletop(), 5)
    frames[list(AWAY)] = tabletop()
    return HardVideo("leaving", encode_mp4(frames, FPS), frozenset(AWAY))


def one_frame() -> HardVideo:
    """The first frame of the stub's reach alone."""
    return HardVideo("one frame", encode_mp4(_stage(tabletop(), 6)[:1], FPS), frozenset())


def fast() -> HardVideo:
    """The stub's reach played at 2000 frames/s (a high-speed camera's rate, or a file's wrong time base): its 49
    frames fall within 25 ms."""
    return HardVideo("2000 frames per second", encode_mp4(_stage(tabletop(), 7), 2000.0), frozenset())


def hard_videos() -> list[HardVideo]:
    return [blank_background(), mirrored(), leaving(), one_frame(), fast()]
