"""Coarse frame buffers the stub hand is ray cast into, and their blending into full-resolution frames.

A Canvas holds one frame's colour and z-buffer at 1/RENDER_SCALE of the frame's resolution. Capsules are cast
many at a time (the capsules of several frames together: numpy's per-call cost, not the pixels, dominates at these
sizes), each over its own block of pixels, every block padded to one size.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from services.planner.backends.stub.raycast import capsule_hits, plane_hits
from services.planner.backends.stub.shading import Material, shade
from shared.schemas.common import Intrinsics

RENDER_SCALE = 2
"""The hand is cast at 1/RENDER_SCALE of the frame's resolution and blended in with bilinear upsampling: a quarter
of the rays, and a silhouette as soft as a camera's."""
NAIL_FROM, NAIL_FACING = 0.35, 0.35
"""A nail covers the distal phalanx beyond this fraction of its axis, where the normal faces this much dorsally."""
CREASE_WIDTH = 0.0015
"""Skin within this distance (m) of a finger joint, along the finger, lies in the joint's crease."""
NEAREST = 0.05
"""Closest depth a block's size is computed for, meters: nearer parts of the forearm may be clipped."""


@dataclass(frozen=True)
class Grid:
    """Pixel rays of the coarse resolution: rx (w,), ry (h,) as in raycast, and the intrinsics that made them."""

    k: Intrinsics
    width: int
    height: int
    rx: np.ndarray
    ry: np.ndarray

    @classmethod
    def coarse(cls, k: Intrinsics, width: int, height: int) -> "Grid":
        """The grid RENDER_SCALE times coarser than a (width, height) image with intrinsics k."""
        s = RENDER_SCALE
        # Pixel centres: full-resolution u is (u + 0.5) / s - 0.5 at the coarse resolution, as cv2.resize has it.
        k = Intrinsics(fx=k.fx / s, fy=k.fy / s, cx=(k.cx + 0.5) / s - 0.5, cy=(k.cy + 0.5) / s - 0.5)
        width, height = -(-width // s), -(-height // s)
        rx = ((np.arange(width) - k.cx) / k.fx).astype(np.float32)
        ry = ((np.arange(height) - k.cy) / k.fy).astype(np.float32)
        return cls(k, width, height, rx, ry)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixels (..., 2) of camera-frame points (..., 3), meters."""
        k = self.k
        return np.stack(
            [k.fx * points[..., 0] / points[..., 2] + k.cx, k.fy * points[..., 1] / points[..., 2] + k.cy], axis=-1
        )


@dataclass(frozen=True)
class Capsules:
    """P capsules to cast together, camera frame, meters."""

    a: np.ndarray
    """(P, 3) axis start."""
    b: np.ndarray
    """(P, 3) axis end."""
    radius: np.ndarray
    """(P,)"""
    volar: np.ndarray
    """(P, 3) unit palm-side direction: surfaces facing it take the volar albedo."""
    nail: np.ndarray
    """(P,) bool, a fingertip: it carries a nail on its dorsal side."""
    crease: np.ndarray
    """(P, 2) bool, whether the start and the end of the axis are finger joints with a crease."""
    squash: tuple[np.ndarray, np.ndarray] | None = None
    """raycast.capsule_hits' `squash`."""

    def take(self, keep: np.ndarray) -> "Capsules":
        squash = None if self.squash is None else (self.squash[0][keep], self.squash[1][keep])
        return Capsules(
            self.a[keep], self.b[keep], self.radius[keep], self.volar[keep], self.nail[keep], self.crease[keep], squash
        )


class Canvas:
    """One frame being drawn at the coarse resolution: colour, z-buffer and the box around everything drawn."""

    def __init__(self, grid: Grid) -> None:
        self.g = grid
        self.color = np.zeros((grid.height, grid.width, 3), np.uint8)
        self.depth = np.full((grid.height, grid.width), np.inf, dtype=np.float32)
        self.box = [grid.width, grid.height, 0, 0]

    def grow(self, x0: int, y0: int, x1: int, y1: int) -> None:
        self.box = [min(self.box[0], x0), min(self.box[1], y0), max(self.box[2], x1), max(self.box[3], y1)]

    def keep(self, x0: int, y0: int, z: np.ndarray, rgb: np.ndarray) -> None:
        """Store a block of hits (depth z, colour rgb) at (x0, y0) where it is nearer than the z-buffer."""
        block = (slice(y0, y0 + z.shape[0]), slice(x0, x0 + z.shape[1]))
        closer = z < self.depth[block]
        np.copyto(self.color[block], rgb, where=closer[..., None])
        np.copyto(self.depth[block], z, where=closer)

    def polygon(
        self, vertices: np.ndarray, normal: np.ndarray, material: Material, volar: bool, dome: float = 0.0
    ) -> None:
        """Planar polygon (camera frame, m) with its normal toward the camera, `volar` if it is the palm side.

        `dome` (1/m) tilts the shading normal away from the centre by this much per meter of distance, so that
        the polygon shades like a shallow dome."""
        g = self.g
        pixels = g.project(vertices)
        x0, y0 = np.maximum(np.floor(pixels.min(axis=0)).astype(int) - 1, 0)
        x1, y1 = np.minimum(np.ceil(pixels.max(axis=0)).astype(int) + 2, (g.width, g.height))
        if x0 >= x1 or y0 >= y1:
            return
        self.grow(x0, y0, x1, y1)
        rx, ry = g.rx[None, x0:x1], g.ry[y0:y1, None]
        inside = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillPoly(inside, [np.round(pixels - (x0, y0)).astype(np.int32)], 1)
        z = np.where(inside.astype(bool), plane_hits(rx, ry, vertices[0], normal), np.float32(np.inf))
        n = tuple(np.full(z.shape, float(c), np.float32) for c in normal)
        if dome:
            cx, cy, cz = vertices.mean(axis=0).tolist()
            with np.errstate(invalid="ignore"):
                n = (n[0] + dome * (rx * z - cx), n[1] + dome * (ry * z - cy), n[2] + dome * (z - cz))
                norm = np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
                n = (n[0] / norm, n[1] / norm, n[2] / norm)
        self.keep(x0, y0, z, shade(rx, ry, (n[0], n[1], n[2]), material, 1.0 if volar else 0.0, None, None))

    def composite(self, frame: np.ndarray) -> None:
        """Blend the drawn hand into `frame` ((H, W, 3) uint8 RGB at full resolution, in place)."""
        box = self._full_box(frame.shape[1], frame.shape[0])
        if box is None:
            return
        (x0, y0, x1, y1), (fx0, fy0, fx1, fy1) = box
        size = (fx1 - fx0, fy1 - fy0)
        drawn = np.isfinite(self.depth[y0:y1, x0:x1])
        # The colour buffer is 0 wherever nothing was drawn: premultiplied by a 0/1 coverage, exact in uint8.
        coverage = cv2.cvtColor(drawn.astype(np.uint8) * np.uint8(255), cv2.COLOR_GRAY2RGB)
        uncovered = 255 - cv2.resize(coverage, size, interpolation=cv2.INTER_LINEAR)
        colour = cv2.resize(self.color[y0:y1, x0:x1], size, interpolation=cv2.INTER_LINEAR)
        target = frame[fy0:fy1, fx0:fx1]
        target[:] = cv2.add(cv2.multiply(target, uncovered, scale=1.0 / 255.0), colour)

    def full_depth(self, width: int, height: int) -> np.ndarray:
        """The z-buffer at full resolution (H, W) float32, meters (camera z), inf where nothing was drawn."""
        depth = np.full((height, width), np.inf, dtype=np.float32)
        box = self._full_box(width, height)
        if box is not None:
            (x0, y0, x1, y1), (fx0, fy0, fx1, fy1) = box
            depth[fy0:fy1, fx0:fx1] = cv2.resize(
                self.depth[y0:y1, x0:x1], (fx1 - fx0, fy1 - fy0), interpolation=cv2.INTER_NEAREST
            )
        return depth

    def _full_box(self, width: int, height: int) -> tuple[tuple[int, int, int, int], tuple[int, int, int, int]] | None:
        """The drawn box, one coarse pixel wider (for the bilinear fade), in coarse and in full-resolution pixels."""
        x0, y0, x1, y1 = self.box
        if x0 >= x1 or y0 >= y1:
            return None
        x0, y0, x1, y1 = max(x0 - 1, 0), max(y0 - 1, 0), min(x1 + 1, self.g.width), min(y1 + 1, self.g.height)
        s = RENDER_SCALE
        return (x0, y0, x1, y1), (x0 * s, y0 * s, min(x1 * s, width), min(y1 * s, height))


def cast_capsules(canvases: list[Canvas], owner: np.ndarray, caps: Capsules, material: Material) -> None:
    """Draw capsules (P) into the canvases they belong to (`owner`, (P,) indices into `canvases`)."""
    g = canvases[0].g
    ends = g.project(np.stack([caps.a, caps.b], axis=1))
    near = np.maximum(np.minimum(caps.a[:, 2], caps.b[:, 2]) - caps.radius, NEAREST)
    margin = (caps.radius * max(g.k.fx, g.k.fy) / near + 1.0)[:, None]
    lo = np.maximum(np.floor(ends.min(axis=1) - margin).astype(int), 0)
    hi = np.minimum(np.ceil(ends.max(axis=1) + margin).astype(int) + 1, (g.width, g.height))
    seen = np.all(lo < hi, axis=1)
    if not seen.any():
        return
    caps, owner, lo, hi = caps.take(seen), owner[seen], lo[seen], hi[seen]
    for i, (low, high) in zip(owner, zip(lo, hi)):
        canvases[i].grow(*low, *high)
    w, h = (hi - lo).max(axis=0)
    # One block size for all; a block that would cross the image's edge slides back inside it.
    lo = np.minimum(lo, (g.width - w, g.height - h))
    rx = g.rx[lo[:, :1] + np.arange(w)][:, None, :]
    ry = g.ry[lo[:, 1:] + np.arange(h)][:, :, None]
    z, normal, axial = capsule_hits(rx, ry, caps.a, caps.b, caps.radius, caps.squash)
    volar = caps.volar[:, :, None, None].astype(np.float32)
    length = np.linalg.norm(caps.b - caps.a, axis=1)[:, None, None].astype(np.float32)
    nail = crease = None
    with np.errstate(invalid="ignore"):
        facing = normal[0] * volar[:, 0] + normal[1] * volar[:, 1] + normal[2] * volar[:, 2]
        weight = np.clip(facing * 0.5 + 0.5, 0.0, 1.0)
        if caps.nail.any():
            nail = caps.nail[:, None, None] & (axial > NAIL_FROM * length) & (facing < -NAIL_FACING)
        if caps.crease.any():
            crease = (caps.crease[:, :1, None] & (np.abs(axial) < CREASE_WIDTH)) | (
                caps.crease[:, 1:, None] & (np.abs(axial - length) < CREASE_WIDTH)
            )
    rgb = shade(rx, ry, normal, material, weight, nail, crease)
    for p, (i, (x0, y0)) in enumerate(zip(owner, lo)):
        canvases[i].keep(x0, y0, z[p], rgb[p])
