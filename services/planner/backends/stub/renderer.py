"""Draws the stub hand into RGB frames by ray casting its capsules and polygons against a z-buffer.

Each primitive is intersected exactly over the pixels its projection may cover, so occlusion is per pixel and the
depth map is the depth of the surface actually drawn. Primitives: the forearm and sleeve (flattened capsules), the
palm (a slab: one face and a rim of capsules), the thenar eminence, the thumb-index web, and three capsules per
finger.
"""

from collections.abc import Sequence

import numpy as np

from services.planner.backends.stub.canvas import Canvas, Capsules, Grid, cast_capsules
from services.planner.backends.stub.hand_model import FINGERS, FOREARM, PALM_RADIUS, THENAR_RADIUS, HandGeometry
from services.planner.backends.stub.shading import Look
from shared.schemas.common import Intrinsics

CHUNK = 8
"""Frames drawn together: numpy's per-call cost is shared by their primitives, memory stays a few tens of MB."""
DOME = 4.0
"""The palm face shades as a shallow dome (canvas.Canvas.polygon's `dome`, 1/m), as the back of a hand is."""
_RADII = np.array([f.radii for f in FINGERS]).reshape(-1)
_NAILS = np.tile([False, False, True], len(FINGERS))
# Creases at PIP and DIP (thumb: MCP and IP), on both phalanges that meet there; none at the MCP or the tip.
_CREASES = np.tile([[False, True], [True, True], [True, False]], (len(FINGERS), 1))


class HandRenderer:
    """Renders HandGeometry frames through one pinhole camera."""

    def __init__(self, intrinsics: Intrinsics, width: int, height: int) -> None:
        self.width, self.height = width, height
        self._grid = Grid.coarse(intrinsics, width, height)

    def render(self, frames: np.ndarray, hand: HandGeometry, times: Sequence[int], look: Look) -> None:
        """Draw frame times[i] of `hand` into frames[i] ((N, H, W, 3) uint8 RGB, in place)."""
        for start in range(0, len(times), CHUNK):
            chunk = np.asarray(times[start : start + CHUNK])
            canvases = self._draw(hand, chunk, look)
            for canvas, frame in zip(canvases, frames[start : start + CHUNK]):
                canvas.composite(frame)

    def depth(self, hand: HandGeometry, t: int, look: Look) -> np.ndarray:
        """Depth (H, W) float32 of frame t of `hand` as `render` draws it, meters (camera z), inf where no hand."""
        return self._draw(hand, np.array([t]), look)[0].full_depth(self.width, self.height)

    def _draw(self, hand: HandGeometry, times: np.ndarray, look: Look) -> list[Canvas]:
        canvases = [Canvas(self._grid) for _ in times]
        n = len(times)
        owner = np.arange(n)
        palm_normal = hand.palm_normal[times]
        for part, ((_, _, radius, ratio), material) in enumerate(zip(FOREARM, (look.skin, look.sleeve))):
            ends = hand.forearm[times, part]
            cast_capsules(
                canvases,
                owner,
                Capsules(
                    ends[:, 0],
                    ends[:, 1],
                    np.full(n, radius),
                    palm_normal,
                    np.zeros(n, bool),
                    np.zeros((n, 2), bool),
                    (palm_normal, np.full(n, ratio)),
                ),
                material,
            )
        for canvas, t in zip(canvases, times):
            _palm_faces(canvas, hand, t, look)
        # The palm's rim (one capsule per outline edge) and the thenar eminence.
        outline = hand.palm[times]
        starts = np.concatenate([outline, hand.thenar[times, :1]], axis=1)
        ends = np.concatenate([np.roll(outline, -1, axis=1), hand.thenar[times, 1:]], axis=1)
        per_frame = starts.shape[1]
        radii = np.tile(np.append(np.full(per_frame - 1, PALM_RADIUS), THENAR_RADIUS), n)
        cast_capsules(
            canvases,
            np.repeat(owner, per_frame),
            Capsules(
                starts.reshape(-1, 3),
                ends.reshape(-1, 3),
                radii,
                np.repeat(palm_normal, per_frame, axis=0),
                np.zeros(n * per_frame, bool),
                np.zeros((n * per_frame, 2), bool),
            ),
            look.skin,
        )
        phalanges = hand.phalanges[times].reshape(-1, 2, 3)
        cast_capsules(
            canvases,
            np.repeat(owner, len(_RADII)),
            Capsules(
                phalanges[:, 0],
                phalanges[:, 1],
                np.tile(_RADII, n),
                hand.volar[times].reshape(-1, 3),
                np.tile(_NAILS, n),
                np.tile(_CREASES, (n, 1)),
            ),
            look.skin,
        )
        return canvases


def _palm_faces(canvas: Canvas, hand: HandGeometry, t: int, look: Look) -> None:
    """The palm slab's face toward the camera (its rim is capsules) and the thumb-index web."""
    outline, normal = hand.palm[t], hand.palm_normal[t]
    side = -1.0 if np.dot(normal, outline.mean(axis=0)) > 0 else 1.0
    canvas.polygon(outline + side * PALM_RADIUS * normal, side * normal, look.skin, volar=side > 0, dome=DOME)
    web = hand.web[t]
    web_normal = np.cross(web[1] - web[0], web[2] - web[0])
    web_normal /= np.linalg.norm(web_normal)
    if np.dot(web_normal, web[0]) > 0:
        web_normal = -web_normal
    canvas.polygon(web, web_normal, look.skin, volar=bool(np.dot(web_normal, normal) > 0))
