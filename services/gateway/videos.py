"""Uploaded videos (for extraction): probed from their container before anything decodes them."""

from dataclasses import dataclass

from shared.errors import InvalidInput, PayloadTooLarge, UnsupportedMedia
from shared.video import probe, working_size

MAX_VIDEO_BYTES = 200 * 1024 * 1024
MAX_FRAMES = 2000
MAX_SIDE = 3840


@dataclass(frozen=True)
class VideoUpload:
    data: bytes
    width: int
    height: int
    frames: int
    fps: float


def check_video(data: bytes) -> VideoUpload:
    if data[4:8] != b"ftyp":
        raise UnsupportedMedia("video must be an MP4 or MOV file (ISO base media, starting with an ftyp box)")
    info = probe(data)  # raises InvalidInput for an unreadable file
    if info.frames < 1 or info.fps <= 0:
        raise InvalidInput(f"video has {info.frames} frames at {info.fps} fps; nothing to extract")
    if info.frames > MAX_FRAMES:
        raise PayloadTooLarge(f"video has {info.frames} frames; at most {MAX_FRAMES}")
    if max(info.width, info.height) > MAX_SIDE:
        raise PayloadTooLarge(f"video is {info.width}x{info.height}; at most {MAX_SIDE} pixels a side")
    working_size(info.width, info.height, info.frames)  # raises PayloadTooLarge where it cannot be reduced
    return VideoUpload(data, info.width, info.height, info.frames, info.fps)
