"""MP4 video I/O with PyAV: H.264 High, yuv420p, faststart, so that browsers play and seek it."""

import io
import tempfile
from dataclasses import dataclass
from fractions import Fraction

import av
import numpy as np

from shared.errors import InvalidInput

ENCODER_THREADS = 2
"""libx264's threads. Its output bytes depend on how many it uses, and by default it picks that from the
machine's cores; a fixed count makes a video the same bytes on every machine (the test hands' videos, and so what
MediaPipe sees in them, included). Encoding a plan's few hundred frames is not where its time goes."""


@dataclass(frozen=True)
class VideoInfo:
    frames: int
    fps: float
    width: int
    height: int
    codec: str
    profile: str | None
    pix_fmt: str | None


def encode_mp4(frames: np.ndarray, fps: float, crf: int = 18) -> bytes:
    """Encode RGB uint8 frames (T, H, W, 3) as H.264 High / yuv420p with the moov atom first."""
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"frames must be (T, H, W, 3) uint8, got {frames.shape} {frames.dtype}")
    # faststart rewrites the file in a second pass, which needs a real file rather than a BytesIO.
    with tempfile.NamedTemporaryFile(suffix=".mp4") as tmp:
        _write_mp4(tmp.name, frames, fps, crf)
        return tmp.read()


def _write_mp4(path: str, frames: np.ndarray, fps: float, crf: int) -> None:
    with av.open(path, mode="w", format="mp4", options={"movflags": "+faststart"}) as container:
        stream = container.add_stream("libx264", rate=Fraction(fps).limit_denominator(1000))
        stream.width, stream.height = frames.shape[2], frames.shape[1]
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
        raise InvalidInput(f"not a readable video: {exc}") from None
    if not container.streams.video:
        container.close()
        raise InvalidInput("the file holds no video stream")
    return container


def probe(data: bytes) -> VideoInfo:
    """Read the header and count frames by demuxing (no decoding)."""
    with _open(data) as container:
        stream = container.streams.video[0]
        count = sum(1 for packet in container.demux(stream) if packet.size)
        rate = stream.average_rate or stream.guessed_rate or 0
        ctx = stream.codec_context
        return VideoInfo(count, float(rate), ctx.width, ctx.height, ctx.name, ctx.profile, ctx.pix_fmt)


def decode_frames(data: bytes, last: int | None = None) -> np.ndarray:
    """All frames (or only the last `last`) as RGB uint8 (T, H, W, 3)."""
    with _open(data) as container:
        try:
            frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
        except av.error.FFmpegError as exc:
            raise InvalidInput(f"the video could not be decoded: {exc}") from None
    if not frames:
        raise InvalidInput("the video holds no frames")
    if last is not None:
        frames = frames[-last:]
    return np.stack(frames)
