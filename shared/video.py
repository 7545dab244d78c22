"""MP4 video I/O with PyAV: H.264 High, yuv420p, faststart, so that browsers play and seek it."""

import io
import math
import tempfile
from dataclasses import dataclass
from fractions import Fraction

import av
import numpy as np

from shared.errors import InvalidInput, PayloadTooLarge

ENCODER_THREADS = 2
"""libx264's threads. Its output bytes depend on how many it uses, and by default it picks that from the
machine's cores; a fixed count makes a video the same bytes on every machine (the test hands' videos, and so what
MediaPipe sees in them, included). Encoding a plan's few hundred frames is not where its time goes."""

FRAME_BUDGET_BYTES = 2**31
"""Decoded RGB frames the extractor holds at most (2 GiB): its tracking reads frames again (backward passes), so it
holds them all at once, and a minute of 1080p at 30 fps takes 11 GB. A video whose frames take more is decoded at
a reduced size (working_size). MediaPipe finds the palm in the whole frame at 192x192 and reads the landmarks from
a 224x224 crop of the hand, so a frame of about the planner's 832x480 loses it little."""
MIN_WORKING_SIDE = 240
"""The shorter side, pixels, below which a video is not reduced to fit FRAME_BUDGET_BYTES but refused: a hand a
fifth of such a frame is 50 pixels across, too few for the palm detector."""


@dataclass(frozen=True)
class VideoInfo:
    frames: int
    fps: float
    width: int
    height: int
    """Width and height as displayed: the coded frame's, turned by `quarter_turns`."""
    codec: str
    profile: str | None
    pix_fmt: str | None
    quarter_turns: int = 0
    """Quarter turns counterclockwise (0-3) from the coded frame to the displayed one: a phone's portrait video is
    coded landscape with a display rotation, which players apply and so does decode_frames."""


def encode_mp4(frames: np.ndarray, fps: float, crf: int = 18, quarter_turns: int = 0) -> bytes:
    """Encode RGB uint8 frames (T, H, W, 3) as H.264 High / yuv420p with the moov atom first, to be displayed turned
    `quarter_turns` counterclockwise (a display rotation, as a phone records portrait video)."""
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"frames must be (T, H, W, 3) uint8, got {frames.shape} {frames.dtype}")
    # faststart rewrites the file in a second pass, which needs a real file rather than a BytesIO.
    with tempfile.NamedTemporaryFile(suffix=".mp4") as tmp:
        _write_mp4(tmp.name, frames, fps, crf, quarter_turns)
        return tmp.read()


def _write_mp4(path: str, frames: np.ndarray, fps: float, crf: int, quarter_turns: int) -> None:
    with av.open(path, mode="w", format="mp4", options={"movflags": "+faststart"}) as container:
        stream = container.add_stream("libx264", rate=Fraction(fps).limit_denominator(1000))
        stream.width, stream.height = frames.shape[2], frames.shape[1]
        if quarter_turns % 4:
            stream.set_display_rotation(90 * (quarter_turns % 4))
        stream.pix_fmt = "yuv420p"
        stream.profile = "high"
        stream.options = {"crf": str(crf), "preset": "veryfast", "threads": str(ENCODER_THREADS)}
        for rgb in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


def _open(data: bytes) -> av.container.InputContainer:
    try:
        container = av.open(io.BytesIO(data), mode="r")
    except (av.error.FFmpegError, ValueError) as exc:
        raise InvalidInput(f"not a readable video ({_reason(exc)})") from None
    if not container.streams.video:
        container.close()
        raise InvalidInput("the file holds no video stream")
    return container


def _reason(error: Exception) -> str:
    """FFmpeg's own words for an error, without its error number and the '<none>' file name of an in-memory file."""
    return getattr(error, "strerror", None) or str(error)


def probe(data: bytes) -> VideoInfo:
    """Read the header, count frames by demuxing and decode the first frame for its display rotation."""
    with _open(data) as container:
        stream = container.streams.video[0]
        count = sum(1 for packet in container.demux(stream) if packet.size)
        rate = stream.average_rate or stream.guessed_rate or 0
        ctx = stream.codec_context
        turns = _quarter_turns(data)
        width, height = (ctx.height, ctx.width) if turns % 2 else (ctx.width, ctx.height)
        return VideoInfo(count, float(rate), width, height, ctx.name, ctx.profile, ctx.pix_fmt, turns)


def _quarter_turns(data: bytes) -> int:
    """The first frame's display rotation in quarter turns counterclockwise (0-3), to the nearest; 0 where it does
    not decode (decode_frames says why)."""
    with _open(data) as container:
        try:
            frame = next(container.decode(video=0), None)
        except av.error.FFmpegError:
            return 0
    return 0 if frame is None else round(frame.rotation / 90) % 4


def working_size(width: int, height: int, frames: int, budget_bytes: int = FRAME_BUDGET_BYTES) -> tuple[int, int]:
    """The (width, height) a video of `frames` frames of width x height is decoded at for extraction: its own, or
    scaled down (its aspect kept) until its RGB frames fit `budget_bytes`. PayloadTooLarge where that would leave
    the shorter side under MIN_WORKING_SIDE."""
    scale = min(1.0, math.sqrt(budget_bytes / (3 * width * height * max(frames, 1))))
    if scale == 1.0:
        return width, height
    size = (int(width * scale), int(height * scale))
    if min(size) < MIN_WORKING_SIDE:
        raise PayloadTooLarge(
            f"video is too long to extract at once: its {frames} frames of {width}x{height} would have to be "
            f"reduced to {size[0]}x{size[1]}; at most {budget_bytes // (3 * width * height)} frames at this size"
        )
    return size


def decode_frames(
    data: bytes, last: int | None = None, size: tuple[int, int] | None = None, info: VideoInfo | None = None
) -> np.ndarray:
    """All frames (or only the last `last`) as RGB uint8 (T, H, W, 3), upright as displayed (VideoInfo.quarter_turns),
    at `size` (width, height) when given, else at the first frame's; a frame of another size is resized to it by
    area averaging. The frames are decoded into one array sized by a count of the video's packets (`info`, the
    video's probe where the caller has it), so a long video takes its decoded size in memory once, not twice."""
    info = info or probe(data)
    counted, turns = info.frames, info.quarter_turns
    out: np.ndarray | None = None
    extra: list[np.ndarray] = []  # frames beyond the packets' count, should a container hide any
    count = 0
    with _open(data) as container:
        try:
            for frame in container.decode(video=0):
                shown = (frame.height, frame.width) if turns % 2 else (frame.width, frame.height)
                width, height = size or (shown if out is None else (out.shape[2], out.shape[1]))
                if shown != (width, height):
                    coded = (height, width) if turns % 2 else (width, height)
                    frame = frame.reformat(width=coded[0], height=coded[1], interpolation="AREA")
                rgb = np.rot90(frame.to_ndarray(format="rgb24"), turns)
                if out is None:
                    out = np.empty((max(counted, 1), *rgb.shape), np.uint8)
                if count < len(out):
                    out[count] = rgb
                else:
                    extra.append(rgb)
                count += 1
        except av.error.FFmpegError as exc:
            raise InvalidInput(f"the video could not be decoded ({_reason(exc)})") from None
    if out is None:
        raise InvalidInput("the video holds no frames")
    frames = np.concatenate([out, np.stack(extra)]) if extra else out[:count]
    return frames[-last:].copy() if last is not None else frames
