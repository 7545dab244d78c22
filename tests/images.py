"""Small real images made on the fly for tests."""

import io
import struct
import zlib

import numpy as np
from PIL import Image


def scene(width: int = 640, height: int = 480, fmt: str = "JPEG") -> bytes:
    rng = np.random.default_rng(0)
    pixels = np.zeros((height, width, 3), np.uint8)
    pixels[:] = (150, 110, 70)
    pixels[height // 3 :] = (120, 85, 50)
    pixels += rng.integers(0, 20, pixels.shape, dtype=np.uint8)
    out = io.BytesIO()
    Image.fromarray(pixels).save(out, format=fmt)
    return out.getvalue()


def _chunk(kind: bytes, payload: bytes) -> bytes:
    return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload))


def huge_png_header(width: int, height: int, bit_depth: int = 8) -> bytes:
    """A greyscale PNG that declares width x height pixels but carries almost no data (a decompression-bomb
    probe)."""
    ihdr = struct.pack(">IIBBBBB", width, height, bit_depth, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _chunk(b"IHDR", ihdr)
        + _chunk(b"IDAT", zlib.compress(b"\x00" * 64))
        + _chunk(b"IEND", b"")
    )
