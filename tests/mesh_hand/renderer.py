"""Ray-cast renderer of the mesh hand scene (Embree, through embreex, the ray engine trimesh uses): shaded
surfaces over a background image.

Rays are cast only inside the projected bounding box of the surfaces, one per pixel, and `SUPERSAMPLE` x
`SUPERSAMPLE` per pixel on edges, averaged (anti-aliased edges, as a camera's optics give). Shading: a key light
(Lambert with a soft wrap, as skin scatters light under its surface, plus a Blinn-Phong highlight) and an ambient
term; no cast shadows. Pixel (u, v) is centred at u = fx x / z + cx (shared.geometry.project), camera frame
OpenCV.
"""

from dataclasses import dataclass

import cv2
import numpy as np
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from shared.schemas.common import Intrinsics
from tests.mesh_hand.mesh import Surface

SUPERSAMPLE = 3
COARSE_PX = 4
MARGIN_PX = 3
DEPTH_STEP_M = 0.008
"""A jump in depth between neighbouring pixels this large is an occluding edge."""


@dataclass(frozen=True)
class Look:
    """How a scene's surfaces look, per material, and its light."""

    albedo: np.ndarray
    """(materials, 3) linear RGB 0..1, indexed by tests.mesh_hand.mesh.Material."""
    shininess: np.ndarray
    """(materials,) Blinn-Phong exponent."""
    specular: np.ndarray
    """(materials,) highlight strength."""
    light: np.ndarray
    """(3,) unit direction the light travels, camera frame."""
    ambient: float
    wrap: float
    """Diffuse wrap (0 = Lambert): light reaches this far past the terminator."""


@dataclass(frozen=True)
class Frame:
    rgb: np.ndarray
    """(H, W, 3) uint8."""
    hand_depth: np.ndarray
    """(H, W) camera z (meters) of the hand where a pixel centre's ray first hits the hand, 0 elsewhere."""


def _to_srgb(linear: np.ndarray) -> np.ndarray:
    return np.where(
        linear <= 0.0031308, 12.92 * linear, 1.055 * np.power(np.clip(linear, 0.0031308, None), 1 / 2.4) - 0.055
    )


LUT_STEPS = 4095
SRGB_LUT = np.round(255 * _to_srgb(np.linspace(0, 1, LUT_STEPS + 1))).astype(np.uint8)
"""Linear 0..1 (in LUT_STEPS steps) -> sRGB uint8: the conversion by table, one lookup per pixel channel."""


def to_linear(srgb: np.ndarray) -> np.ndarray:
    return np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)


def _box(vertices: np.ndarray, k: Intrinsics, width: int, height: int) -> tuple[int, int, int, int] | None:
    z = np.clip(vertices[:, 2], 1e-3, None)
    u, v = k.fx * vertices[:, 0] / z + k.cx, k.fy * vertices[:, 1] / z + k.cy
    u0, u1 = max(int(np.floor(u.min())) - MARGIN_PX, 0), min(int(np.ceil(u.max())) + MARGIN_PX + 1, width)
    v0, v1 = max(int(np.floor(v.min())) - MARGIN_PX, 0), min(int(np.ceil(v.max())) + MARGIN_PX + 1, height)
    return (u0, v0, u1, v1) if u1 > u0 and v1 > v0 else None


def _rays(k: Intrinsics, us: np.ndarray, vs: np.ndarray) -> np.ndarray:
    d = np.column_stack([(us - k.cx) / k.fx, (vs - k.cy) / k.fy, np.ones_like(us)])
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _shade(scene: Surface, look: Look, tri: np.ndarray, bary: np.ndarray, view: np.ndarray) -> np.ndarray:
    """Linear RGB (N, 3) of hits on triangles `tri` at barycentric coordinates `bary` (N, 3) seen along `view`."""
    normal = np.einsum("nk,nki->ni", bary, scene.normals[scene.faces[tri]])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-12
    # Normals face the viewer: thin parts seen from behind still light from their visible side.
    normal *= np.where(np.einsum("ni,ni->n", normal, view) > 0, -1.0, 1.0)[:, None]
    to_light = -look.light
    lit = normal @ to_light
    diffuse = np.clip((lit + look.wrap) / (1 + look.wrap), 0, None)
    half = to_light - view
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    material = scene.materials[tri]
    highlight = (
        np.clip(np.einsum("ni,ni->n", normal, half), 0, None) ** look.shininess[material]
        * look.specular[material]
        * (lit > 0)
    )
    return look.albedo[material] * (look.ambient + (1 - look.ambient) * diffuse)[:, None] + highlight[:, None]


class _Caster:
    """Embree's scene of one frame's triangles; rays start at the camera centre."""

    def __init__(self, scene: Surface) -> None:
        self._scene = rtcore_scene.EmbreeScene()
        TriangleMesh(
            scene=self._scene, vertices=scene.vertices.astype(np.float32), indices=scene.faces.astype(np.int32)
        )

    def first(self, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per ray (N, 3, unit): the first triangle hit (-1 for none), its barycentric coordinates (N, 3) and the
        camera z of the hit (N, NaN for none)."""
        out = self._scene.run(np.zeros(dirs.shape, np.float32), dirs.astype(np.float32), output=1)
        tri = out["primID"].astype(np.int64)
        u, v = out["u"].astype(float), out["v"].astype(float)
        z = np.where(tri >= 0, out["tfar"] * dirs[:, 2], np.nan)
        return tri, np.column_stack([1 - u - v, u, v]), z

    def any(self, dirs: np.ndarray) -> np.ndarray:
        return self._scene.run(np.zeros(dirs.shape, np.float32), dirs.astype(np.float32), query="OCCLUDED") >= 0


def _edges(tri: np.ndarray, z: np.ndarray, materials: np.ndarray) -> np.ndarray:
    """(h, w) bool: pixels whose 4-neighbourhood changes surface (hit or not, material, or a depth step)."""
    label = np.where(tri >= 0, materials[np.maximum(tri, 0)], -1)
    z = np.nan_to_num(z, nan=1e3)
    edge = np.zeros(tri.shape, bool)
    for axis in (0, 1):
        cut = (np.diff(label, axis=axis) != 0) | (np.abs(np.diff(z, axis=axis)) > DEPTH_STEP_M)
        if axis == 0:
            edge[1:] |= cut
            edge[:-1] |= cut
        else:
            edge[:, 1:] |= cut
            edge[:, :-1] |= cut
    return edge


def _coarse_mask(caster: _Caster, k: Intrinsics, grid_u: np.ndarray, grid_v: np.ndarray) -> np.ndarray:
    """(h, w) bool: pixels within COARSE_PX of a hit of rays cast every COARSE_PX pixels, the only pixels worth a
    ray (thin parts are wider than the stride)."""
    coarse_u, coarse_v = grid_u[::COARSE_PX, ::COARSE_PX], grid_v[::COARSE_PX, ::COARSE_PX]
    hit = caster.any(_rays(k, coarse_u.ravel(), coarse_v.ravel()))
    near = cv2.dilate(hit.reshape(coarse_u.shape).astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    return near.repeat(COARSE_PX, axis=0).repeat(COARSE_PX, axis=1)[: grid_u.shape[0], : grid_u.shape[1]]


def render(scene: Surface, hand_faces: int, k: Intrinsics, background: np.ndarray, look: Look) -> Frame:
    """Render `scene` (camera frame, meters; its first `hand_faces` faces are the hand) over `background`
    ((H, W, 3) linear RGB 0..1).

    One ray per pixel centre near the scene (see _coarse_mask); pixels on an edge (see _edges) are cast again
    SUPERSAMPLE x SUPERSAMPLE times and averaged."""
    height, width = background.shape[:2]
    image = background.copy()
    hand_depth = np.zeros((height, width))
    box = _box(scene.vertices, k, width, height)
    if box is not None:
        caster = _Caster(scene)
        u0, v0, u1, v1 = box
        h, w = v1 - v0, u1 - u0
        grid_v, grid_u = np.mgrid[v0:v1, u0:u1].astype(float)
        near = _coarse_mask(caster, k, grid_u, grid_v).ravel()
        all_dirs = _rays(k, grid_u.ravel(), grid_v.ravel())
        tri, bary, z = np.full(h * w, -1), np.zeros((h * w, 3)), np.full(h * w, np.nan)
        tri[near], bary[near], z[near] = caster.first(all_dirs[near])
        on_hand = (tri >= 0) & (tri < hand_faces)
        hand_depth[v0:v1, u0:u1] = np.where(on_hand, z, 0.0).reshape(h, w)
        edge = _edges(tri.reshape(h, w), z.reshape(h, w), scene.materials).ravel()
        window = background[v0:v1, u0:u1].reshape(-1, 3).copy()
        flat = ~edge & (tri >= 0)
        window[flat] = _shade(scene, look, tri[flat], bary[flat], all_dirs[flat])
        offsets = (np.arange(SUPERSAMPLE) + 0.5) / SUPERSAMPLE - 0.5
        du, dv = (a.ravel() for a in np.meshgrid(offsets, offsets))
        sub_dirs = _rays(k, (grid_u.ravel()[edge][:, None] + du).ravel(), (grid_v.ravel()[edge][:, None] + dv).ravel())
        sub_tri, sub_bary, _ = caster.first(sub_dirs)
        samples = np.repeat(window[edge], SUPERSAMPLE**2, axis=0)
        hit = sub_tri >= 0
        samples[hit] = _shade(scene, look, sub_tri[hit], sub_bary[hit], sub_dirs[hit])
        window[edge] = samples.reshape(-1, SUPERSAMPLE**2, 3).mean(axis=1)
        image[v0:v1, u0:u1] = window.reshape(h, w, 3)
    return Frame(SRGB_LUT[np.round(np.clip(image, 0, 1) * LUT_STEPS).astype(np.int32)], hand_depth)
