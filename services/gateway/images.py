"""Uploaded images: checked from their header before anything is decoded, then turned into the planner's frame.

The planner sees 832x480. An image is first turned upright as its EXIF orientation says (a phone stores a portrait
photo landscape, as the sensor took it, and the turn that shows it upright); every size below, the intrinsics' and
the depth map's included, is the upright image's. An image of another shape is scaled to cover that frame and
centre-cropped; the transform is returned so that intrinsics given for the uploaded image can be mapped onto the
planner frame.
"""

import io
import math

import numpy as np
from PIL import Image, ImageOps, UnidentifiedImageError

from shared.errors import InvalidInput, PayloadTooLarge, UnsupportedMedia
from shared.schemas.common import ImageTransform

MAX_IMAGE_BYTES = 20 * 1024 * 1024
MAX_PIXELS = 40_000_000
MIN_SIDE = 32
"""Pixels; a smaller image scaled up to the planner frame (26x or more) shows the planner nothing to plan on."""
FORMATS = ("PNG", "JPEG", "WEBP")
EXIF_ORIENTATION = 0x0112
TURNED = (5, 6, 7, 8)
"""EXIF orientations that turn the stored image by a quarter turn, swapping its width and height."""
WIDTH, HEIGHT = 832, 480

# Pillow's own bomb guard fires at twice this; our check below answers first, with a clear message.
Image.MAX_IMAGE_PIXELS = MAX_PIXELS


def check_size(size: int, limit: int = MAX_IMAGE_BYTES, what: str = "image") -> None:
    if size == 0:
        raise InvalidInput(f"{what} is empty (0 bytes)")
    if size > limit:
        raise PayloadTooLarge(f"{what} is {size / 2**20:.1f} MiB; at most {limit / 2**20:.0f} MiB is accepted")


def to_planner_frame(data: bytes) -> tuple[bytes, ImageTransform]:
    """PNG bytes of the 832x480 planner frame made from an uploaded PNG, JPEG or WebP, and the transform used."""
    check_size(len(data))
    try:
        image: Image.Image = Image.open(io.BytesIO(data))
    except Image.DecompressionBombError:
        raise PayloadTooLarge(f"image has more than {MAX_PIXELS // 10**6} megapixels") from None
    except (UnidentifiedImageError, OSError, ValueError):
        raise UnsupportedMedia("image is not a PNG, JPEG or WebP image") from None
    if image.format not in FORMATS:
        raise UnsupportedMedia(f"image format {image.format} is not accepted; send PNG, JPEG or WebP")
    turned = _orientation(image) in TURNED
    width, height = image.size[::-1] if turned else image.size
    if width * height > MAX_PIXELS:
        raise PayloadTooLarge(
            f"image is {width}x{height} ({width * height / 1e6:.0f} megapixels); at most {MAX_PIXELS // 10**6}"
        )
    if min(width, height) < MIN_SIDE:
        raise InvalidInput(f"image is {width}x{height}; at least {MIN_SIDE} pixels a side")
    scale = max(WIDTH / width, HEIGHT / height)
    size = (math.ceil(width * scale), math.ceil(height * scale))
    offset = ((size[0] - WIDTH) // 2, (size[1] - HEIGHT) // 2)
    try:
        # JPEG: decode at a reduced DCT scale when the target is much smaller (the stored image's own axes).
        image.draft("RGB", size[::-1] if turned else size)
        image = _rgb(ImageOps.exif_transpose(image))
    except (OSError, SyntaxError, ValueError) as exc:
        raise InvalidInput(f"image is truncated or corrupt ({exc})") from None
    frame = resize_bicubic(
        image,
        (offset[0] / scale, offset[1] / scale, (offset[0] + WIDTH) / scale, (offset[1] + HEIGHT) / scale),
        (width, height),
    )
    out = io.BytesIO()
    frame.save(out, format="PNG", compress_level=1)
    transform = ImageTransform(
        original_width=width,
        original_height=height,
        width=WIDTH,
        height=HEIGHT,
        scale=scale,
        offset_x=offset[0],
        offset_y=offset[1],
    )
    return out.getvalue(), transform


def _rgb(image: Image.Image) -> Image.Image:
    """The image in 8-bit RGB. A 16-bit greyscale PNG (Pillow's modes I;16 and I) is scaled from its 16-bit range:
    Pillow's own conversion clips it at 255, which leaves nearly every pixel white."""
    if image.mode.startswith("I"):
        grey = (np.clip(np.asarray(image, dtype=np.int32), 0, 65535) + 128) // 257  # 65535 / 255 = 257, rounded
        image = Image.fromarray(grey.astype(np.uint8), "L")
    return image.convert("RGB")


def _orientation(image: Image.Image) -> int:
    """The image's EXIF orientation (1: stored upright), 1 where its EXIF cannot be read."""
    try:
        return int(image.getexif().get(EXIF_ORIENTATION, 1))
    except (OSError, SyntaxError, ValueError, TypeError):
        return 1


def resize_bicubic(
    image: Image.Image, box: tuple[float, float, float, float], original: tuple[int, int]
) -> Image.Image:
    """The planner frame cut from `box` (pixels of the `original` width x height; `image` may be a JPEG decoded
    at a reduced scale) with bicubic interpolation on float pixels, rounded to 8 bits once: as the reference
    resizes its frames (torchvision's antialiased bicubic on float tensors, which Pillow's float-mode resampling
    matches to 1e-4 of the pixel range)."""
    fx, fy = image.width / original[0], image.height / original[1]
    scaled = (box[0] * fx, box[1] * fy, box[2] * fx, box[3] * fy)
    bands = [
        np.asarray(band.convert("F").resize((WIDTH, HEIGHT), Image.Resampling.BICUBIC, box=scaled))
        for band in image.split()
    ]
    return Image.fromarray(np.clip(np.round(np.stack(bands, axis=-1)), 0, 255).astype(np.uint8))


def depth_png(data: bytes, size: tuple[int, int], transform: ImageTransform | None = None) -> bytes:
    """A user's depth map (16-bit PNG, millimetres, `size` = width x height of the image or video it belongs to),
    mapped onto the planner frame through `transform` when given, as a 16-bit PNG."""
    try:
        depth: Image.Image = Image.open(io.BytesIO(data))
        if depth.format != "PNG" or depth.mode not in ("I;16", "I;16B", "I"):
            raise InvalidInput(f"depth must be a 16-bit PNG in millimetres, got {depth.format} mode {depth.mode}")
        # Its size is in the header: a map of the wrong size is refused before its pixels are decompressed.
        if depth.size != size:
            raise InvalidInput(
                f"depth is {depth.size[0]}x{depth.size[1]} but must match its image, {size[0]}x{size[1]}"
            )
        depth.load()
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError, Image.DecompressionBombError):
        raise InvalidInput("depth is not a readable 16-bit PNG") from None
    if transform is not None:
        scaled = (math.ceil(size[0] * transform.scale), math.ceil(size[1] * transform.scale))
        left, top = int(transform.offset_x), int(transform.offset_y)
        depth = depth.resize(scaled, Image.Resampling.NEAREST).crop(
            (left, top, left + transform.width, top + transform.height)
        )
    out = io.BytesIO()
    depth.save(out, format="PNG")
    return out.getvalue()
