"""`stages/<k>/history.safetensors`: the frames stage k + 1 continues from, kept losslessly.

The reference hands the previous stage's float video to the next stage in memory; an 8-bit H.264 round trip
would cost 28-42 dB of PSNR. A stage keeps its last `history_frames` frames as float32 RGB in [0, 1] (the
backend's output before rounding to 8 bits), so a stage retried on another worker gets the very same history.
"""

import numpy as np
from safetensors.numpy import load, save

KEY = "frames"
"""The one tensor in the file: (h, height, width, 3) float32 RGB in [0, 1]."""


def history_bytes(frames: np.ndarray) -> bytes:
    if frames.dtype != np.float32 or frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(f"history must be (h, H, W, 3) float32, got {frames.shape} {frames.dtype}")
    return save({KEY: np.ascontiguousarray(frames)})


def load_history(data: bytes) -> np.ndarray:
    return load(data)[KEY]
