"""The planner frame is resized as the reference resizes its frames: bicubic on float pixels (torchvision's
antialiased bicubic on float tensors), rounded to 8 bits once; a photo stored turned is turned upright first."""

import io

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from PIL import Image

from services.gateway.images import EXIF_ORIENTATION, to_planner_frame
from tests.images import scene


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


@pytest.mark.parametrize(("orientation", "turns"), [(6, 1), (8, -1), (3, 2)])
def test_a_photo_stored_turned_is_planned_upright(orientation: int, turns: int) -> None:
    """A phone's portrait photo is stored as the sensor took it, with the EXIF orientation that turns it upright: the
    planner frame is the upright photo's, its size the upright one's."""
    upright = np.asarray(Image.open(io.BytesIO(scene(480, 640))).convert("RGB")).copy()
    upright[: 640 // 4, : 480 // 4] = (250, 250, 250)  # a corner that shows which way up it is
    exif = Image.Exif()
    exif[EXIF_ORIENTATION] = orientation
    stored, plain = io.BytesIO(), io.BytesIO()
    Image.fromarray(np.ascontiguousarray(np.rot90(upright, turns))).save(stored, format="JPEG", exif=exif)
    Image.fromarray(upright).save(plain, format="JPEG")
    frame, transform = to_planner_frame(stored.getvalue())
    expected, expected_transform = to_planner_frame(plain.getvalue())
    assert (transform.original_width, transform.original_height) == (480, 640)
    assert transform == expected_transform
    difference = np.abs(
        np.asarray(Image.open(io.BytesIO(frame))).astype(int) - np.asarray(Image.open(io.BytesIO(expected)))
    )
    assert difference.mean() < 4.0  # JPEG's loss on two different stored images


def test_a_16_bit_greyscale_png_is_planned_in_its_own_range() -> None:
    grey = np.random.default_rng(0).integers(0, 256, (480, 640), dtype=np.uint8)
    wide, narrow = io.BytesIO(), io.BytesIO()
    Image.fromarray(grey.astype(np.uint16) * 257).save(wide, format="PNG")
    Image.fromarray(grey).save(narrow, format="PNG")
    frame, _ = to_planner_frame(wide.getvalue())
    expected, _ = to_planner_frame(narrow.getvalue())
    difference = np.abs(
        np.asarray(Image.open(io.BytesIO(frame))).astype(int) - np.asarray(Image.open(io.BytesIO(expected)))
    )
    assert difference.max() <= 1
