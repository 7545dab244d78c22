"""The planner frame is resized as the reference resizes its frames: bicubic on float pixels (torchvision's
antialiased bicubic on float tensors), rounded to 8 bits once."""

import io

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from PIL import Image

from services.gateway.images import to_planner_frame


def reference_resize(image: np.ndarray) -> np.ndarray:
    pixels = torch.from_numpy(image.astype(np.float32)).permute(2, 0, 1)[None]
    out = F.interpolate(pixels, size=(480, 832), mode="bicubic", antialias=True, align_corners=False)
    return np.round(out[0].permute(1, 2, 0).clamp(0, 255).numpy())


@pytest.mark.parametrize(("height", "width"), [(960, 1664), (240, 416)])
def test_planner_frame_is_bicubic_on_float_pixels(height: int, width: int) -> None:
    image = np.random.default_rng(0).integers(0, 256, (height, width, 3), dtype=np.uint8)
    png = io.BytesIO()
    Image.fromarray(image).save(png, format="PNG")
    frame, transform = to_planner_frame(png.getvalue())
    assert (transform.offset_x, transform.offset_y) == (0, 0)
    got = np.asarray(Image.open(io.BytesIO(frame))).astype(np.float32)
    assert np.abs(got - reference_resize(image)).max() <= 1.0  # the float result's rounding, at most
