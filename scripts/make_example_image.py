"""Draw the bundled demo image `examples/tabletop.png`: a wooden table seen from above and in front, with a mug,
an apple, a box, a plate and a banana, under soft light. Procedural and seeded, so the file is reproducible.

    python scripts/make_example_image.py [OUT.png]
"""

import sys
from pathlib import Path

import cv2
import numpy as np

WIDTH, HEIGHT = 832, 480
HORIZON = 150
"""Row where the table's far edge meets the wall, pixels."""


def _wall() -> np.ndarray:
    rows = np.linspace(0.0, 1.0, HORIZON)[:, None, None]
    u = np.linspace(-1.0, 1.0, WIDTH)[None, :, None]
    wall = np.array([206, 200, 188]) * (0.92 + 0.08 * rows - 0.05 * u * u)
    return np.broadcast_to(wall, (HORIZON, WIDTH, 3))


def _table(rng: np.random.Generator) -> np.ndarray:
    """Oak boards running away from the camera, in perspective toward a vanishing point above the image."""
    h = HEIGHT - HORIZON
    v, u = np.mgrid[0:h, 0:WIDTH].astype(float)
    depth = 1.0 / (0.35 + v / h)
    # Board coordinate: lines through the vanishing point (WIDTH / 2, -HORIZON) keep a constant value.
    across = (u - WIDTH / 2) / (v + 2.5 * HORIZON)
    grain_noise = cv2.GaussianBlur(rng.normal(0.0, 1.0, (h, WIDTH)), (0, 0), sigmaX=1.0, sigmaY=9.0)
    grain = np.sin(across * 200.0 + 6.0 * np.sin(depth * 7.0 + across * 40.0) + 2.0 * grain_noise)
    board = np.floor(across * 9.0 + 0.5)
    seam = np.abs(across * 9.0 + 0.5 - board - 0.5) > 0.485
    tone = 0.9 + 0.1 * np.sin(board * 2.7)[..., None]
    wood = np.array([168, 112, 66]) * tone + (12.0 * grain)[..., None] * np.array([1.0, 0.8, 0.6])
    wood[seam] *= 0.7
    shade = 0.75 + 0.25 * (v / h)[..., None]
    return wood * shade


def _shadow(canvas: np.ndarray, centre: tuple[int, int], axes: tuple[int, int], strength: float) -> None:
    mask = np.zeros(canvas.shape[:2], np.float32)
    cv2.ellipse(mask, centre, axes, 0, 0, 360, 1.0, -1)
    mask = cv2.GaussianBlur(mask, (0, 0), sigmaX=9)
    canvas *= 1.0 - strength * mask[..., None]


def _shaded_ellipse(
    canvas: np.ndarray, centre: tuple[int, int], axes: tuple[int, int], rgb: tuple[int, int, int], angle: float = 0.0
) -> None:
    """A filled ellipse lit from the upper left: brighter toward the light, darker at the rim."""
    mask = np.zeros(canvas.shape[:2], np.uint8)
    cv2.ellipse(mask, centre, axes, angle, 0, 360, 255, -1, cv2.LINE_AA)
    v, u = np.mgrid[0 : canvas.shape[0], 0 : canvas.shape[1]]
    du, dv = (u - centre[0]) / max(axes[0], 1), (v - centre[1]) / max(axes[1], 1)
    light = np.clip(1.05 - 0.35 * np.hypot(du + 0.35, dv + 0.45), 0.55, 1.1)
    alpha = (mask / 255.0)[..., None]
    canvas[:] = canvas * (1 - alpha) + alpha * np.array(rgb) * light[..., None]


def draw() -> np.ndarray:
    """The scene, (HEIGHT, WIDTH, 3) uint8 RGB."""
    rng = np.random.default_rng(20240521)
    canvas = np.concatenate([_wall(), _table(rng)]).astype(np.float32)
    canvas[HORIZON - 3 : HORIZON + 2] *= 0.8
    # Plate, then the objects front to back-ish, each with a soft contact shadow.
    _shadow(canvas, (250, 352), (92, 30), 0.35)
    _shaded_ellipse(canvas, (244, 340), (95, 36), (236, 236, 230))
    _shaded_ellipse(canvas, (244, 342), (66, 24), (222, 222, 216))
    _shadow(canvas, (236, 335), (32, 12), 0.3)
    _shaded_ellipse(canvas, (232, 318), (30, 29), (196, 40, 36))
    cv2.ellipse(canvas, (236, 291), (3, 9), 20, 0, 360, (90, 60, 30), -1, cv2.LINE_AA)
    _shadow(canvas, (560, 300), (60, 18), 0.4)
    body = np.array([[515, 300], [515, 215], [605, 215], [605, 300]], np.int32)
    cv2.fillConvexPoly(canvas, body, (40, 90, 170), cv2.LINE_AA)
    canvas[215:300, 515:545] *= 1.12
    cv2.ellipse(canvas, (560, 215), (45, 12), 0, 0, 360, (70, 120, 200), -1, cv2.LINE_AA)
    cv2.ellipse(canvas, (560, 215), (36, 8), 0, 0, 360, (30, 30, 40), -1, cv2.LINE_AA)
    cv2.ellipse(canvas, (560, 300), (45, 12), 0, 0, 180, (40, 90, 170), -1, cv2.LINE_AA)
    cv2.ellipse(canvas, (612, 258), (22, 28), 0, -90, 90, (40, 90, 170), 9, cv2.LINE_AA)
    _shadow(canvas, (700, 392), (78, 20), 0.4)
    cv2.fillConvexPoly(canvas, np.array([[630, 330], [720, 318], [770, 352], [680, 366]], np.int32), (216, 170, 96))
    cv2.fillConvexPoly(canvas, np.array([[630, 330], [680, 366], [680, 402], [630, 366]], np.int32), (176, 132, 70))
    cv2.fillConvexPoly(canvas, np.array([[680, 366], [770, 352], [770, 388], [680, 402]], np.int32), (150, 110, 58))
    _shadow(canvas, (430, 420), (70, 14), 0.35)
    cv2.ellipse(canvas, (430, 405), (70, 22), -8, 200, 340, (226, 196, 64), 16, cv2.LINE_AA)
    cv2.ellipse(canvas, (430, 405), (70, 22), -8, 200, 340, (246, 220, 96), 6, cv2.LINE_AA)
    return np.clip(canvas, 0, 255).astype(np.uint8)


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1] / "examples" / "tabletop.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    ok, data = cv2.imencode(".png", cv2.cvtColor(draw(), cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:
        raise RuntimeError("OpenCV could not encode the PNG")
    out.write_bytes(data.tobytes())
    print(out, len(data), "bytes")


if __name__ == "__main__":
    main()
