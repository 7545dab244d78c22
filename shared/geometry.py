"""Geometry conventions, written down once.

Camera frame: OpenCV (x right, y down, z forward), meters. World = camera of the first frame (C0).
Quaternions are w, x, y, z with unit norm; services convert with scipy (`as_quat(scalar_first=True)`).
Palm frame of a hand (21 MediaPipe keypoints): origin at the wrist (0); y from the wrist toward the midpoint of the
index (5) and pinky (17) MCP joints; z the palm normal, cross(index MCP - wrist, pinky MCP - wrist) made orthogonal
to y; x = y cross z. For a right hand, z points out of the palm (toward the camera when the palm faces it).
"""

import numpy as np

WRIST, THUMB_TIP, INDEX_MCP, INDEX_TIP, MIDDLE_MCP, PINKY_MCP = 0, 4, 5, 8, 9, 17


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def palm_frame(keypoints: np.ndarray) -> np.ndarray:
    """Rotation (3x3, columns x, y, z) of the palm frame for keypoints of shape (21, 3)."""
    wrist, index, pinky = keypoints[WRIST], keypoints[INDEX_MCP], keypoints[PINKY_MCP]
    y = _unit((index + pinky) / 2 - wrist)
    z = np.cross(index - wrist, pinky - wrist)
    z = _unit(z - np.dot(z, y) * y)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=1)


def pose_matrix(rotation: np.ndarray, position: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = position
    return m


def project(points: np.ndarray, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """Pixels (N, 2) of camera-frame points (N, 3), meters."""
    p = np.asarray(points, dtype=float)
    return np.stack([fx * p[:, 0] / p[:, 2] + cx, fy * p[:, 1] / p[:, 2] + cy], axis=1)


DEFAULT_HFOV_DEG = 60.0
"""Horizontal field of view assumed when a request gives no intrinsics (a typical webcam / phone main camera)."""


def default_intrinsics(width: int, height: int, hfov_deg: float = DEFAULT_HFOV_DEG) -> dict[str, float]:
    """fx = fy from the horizontal field of view, principal point at the image centre."""
    f = (width / 2) / np.tan(np.radians(hfov_deg) / 2)
    return {"fx": float(f), "fy": float(f), "cx": width / 2, "cy": height / 2}


FIELD_OF_VIEW_DEG = (1.0, 170.0)
"""The fields of view across an image's longer side that pinhole intrinsics may give it, degrees. A 2000 mm telephoto
lens on a full-frame sensor sees about 1 degree, a rectilinear ultra-wide about 120. Beyond these the numbers are in
another unit: a phone's focal length in millimetres (about 4) read as pixels gives nearly 180."""


def intrinsics_problem(fx: float, fy: float, cx: float, cy: float, width: int, height: int) -> str | None:
    """Why pinhole intrinsics (pixels) cannot be those of a `width` x `height` image, or None: the field of view each
    focal length gives across the image's longer side must lie within FIELD_OF_VIEW_DEG, and the principal point
    within one image size of the image."""
    low, high = FIELD_OF_VIEW_DEG
    side = max(width, height)
    for name, focal in (("fx", fx), ("fy", fy)):
        view = float(np.degrees(2.0 * np.arctan(side / (2.0 * focal))))
        if not low <= view <= high:
            return (
                f"{name} {focal:g} gives the {width}x{height} image a {view:.3g} degree field of view across its "
                f"{side} pixels, outside {low:g}-{high:g}: fx and fy are in pixels (on a phone's main camera about "
                "0.75 times the image's width)"
            )
    if not (-width <= cx <= 2 * width and -height <= cy <= 2 * height):
        return f"the principal point ({cx:g}, {cy:g}) is more than the image's size outside the {width}x{height} image"
    return None
