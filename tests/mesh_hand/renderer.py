"""Ray-cast renderer of the mesh hand scene (trimesh with Embree): shaded surfaces over a background image.

Rays are cast only inside the projected bounding box of the surfaces, one per pixel, and `SUPERSAMPLE` x
`SUPERSAMPLE` per pixel on edges, averaged (anti-aliased edges, as a camera's optics give). Shading: a key light (Lambert with a soft wrap, as skin
scatters light under its surface, plus a Blinn-Phong highlight), hard shadows cast by the surfaces on each other,
and an ambient term. Pixel (u, v) is centred at u = fx x / z + cx (shared.geometry.project), camera frame OpenCV.
"""

from dataclasses import dataclass

import numpy as np
import trimesh
from trimesh.ray.ray_pyembree import RayMeshIntersector

from shared.schemas.common import Intrinsics
from tests.mesh_hand.mesh import Surface

SUPERSAMPLE = 3
MARGIN_PX = 3
DEPTH_STEP_M = 0.008
"""A jump in depth between neighbouring pixels this large is an occluding edge."""
SHADOW_OFFSET_M = 2e-4
"""Shadow rays start this far off the surface so that they do not hit their own triangle."""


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
    return np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * np.power(np.clip(linear, 0.0031308, None), 1 / 2.4)
                    - 0.055)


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


def _shade(scene: Surface, caster: RayMeshIntersector, look: Look, tri: np.ndarray, points: np.ndarray,
           view: np.ndarray) -> np.ndarray:
    corners = scene.vertices[scene.faces[tri]]
    bary = trimesh.triangles.points_to_barycentric(corners, points)
    normal = np.einsum("nk,nki->ni", bary, scene.normals[scene.faces[tri]])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-12
    # Normals face the viewer: thin parts seen from behind still light from their visible side.
    normal *= np.where(np.einsum("ni,ni->n", normal, view) > 0, -1.0, 1.0)[:, None]
    to_light = -look.light
    lit = np.einsum("ni,i->n", normal, to_light)
    blocked = caster.intersects_any(points + normal * SHADOW_OFFSET_M, np.broadcast_to(to_light, points.shape))
    diffuse = np.clip((lit + look.wrap) / (1 + look.wrap), 0, None) * ~blocked
    half = to_light - view
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    material = scene.materials[tri]
    highlight = (np.clip(np.einsum("ni,ni->n", normal, half), 0, None) ** look.shininess[material]
                 * look.specular[material] * ~blocked * (lit > 0))
    return look.albedo[material] * (look.ambient + (1 - look.ambient) * diffuse)[:, None] + highlight[:, None]


def _cast(caster: RayMeshIntersector, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First hit per ray from the camera centre: triangle (-1 for none) and point (N, 3, NaN for none)."""
    tri, ray, points = caster.intersects_id(np.zeros_like(dirs), dirs, multiple_hits=False, return_locations=True)
    hit_tri, hit_points = np.full(len(dirs), -1), np.full((len(dirs), 3), np.nan)
    hit_tri[ray], hit_points[ray] = tri, points
    return hit_tri, hit_points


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


def render(scene: Surface, hand_faces: int, k: Intrinsics, background: np.ndarray, look: Look) -> Frame:
    """Render `scene` (camera frame, meters; its first `hand_faces` faces are the hand) over `background`
    ((H, W, 3) linear RGB 0..1).

    One ray per pixel centre inside the scene's projected box; pixels on an edge (see _edges) are cast again
    SUPERSAMPLE x SUPERSAMPLE times and averaged."""
    height, width = background.shape[:2]
    image = background.copy()
    hand_depth = np.zeros((height, width))
    box = _box(scene.vertices, k, width, height)
    if box is not None:
        caster = RayMeshIntersector(trimesh.Trimesh(scene.vertices, scene.faces, process=False))
        u0, v0, u1, v1 = box
        h, w = v1 - v0, u1 - u0
        grid_v, grid_u = np.mgrid[v0:v1, u0:u1].astype(float)
        dirs = _rays(k, grid_u.ravel(), grid_v.ravel())
        tri, points = _cast(caster, dirs)
        on_hand = (tri >= 0) & (tri < hand_faces)
        hand_depth[v0:v1, u0:u1] = np.where(on_hand, points[:, 2], 0.0).reshape(h, w)
        edge = _edges(tri.reshape(h, w), points[:, 2].reshape(h, w), scene.materials).ravel()
        window = background[v0:v1, u0:u1].reshape(-1, 3).copy()
        flat = ~edge & (tri >= 0)
        window[flat] = _shade(scene, caster, look, tri[flat], points[flat], dirs[flat])
        offsets = (np.arange(SUPERSAMPLE) + 0.5) / SUPERSAMPLE - 0.5
        du, dv = (a.ravel() for a in np.meshgrid(offsets, offsets))
        sub_u = (grid_u.ravel()[edge][:, None] + du).ravel()
        sub_v = (grid_v.ravel()[edge][:, None] + dv).ravel()
        sub_dirs = _rays(k, sub_u, sub_v)
        sub_tri, sub_points = _cast(caster, sub_dirs)
        samples = np.repeat(window[edge], SUPERSAMPLE ** 2, axis=0)
        hit = sub_tri >= 0
        samples[hit] = _shade(scene, caster, look, sub_tri[hit], sub_points[hit], sub_dirs[hit])
        window[edge] = samples.reshape(-1, SUPERSAMPLE ** 2, 3).mean(axis=1)
        image[v0:v1, u0:u1] = window.reshape(h, w, 3)
    rgb = np.round(255 * _to_srgb(np.clip(image, 0, 1))).astype(np.uint8)
    return Frame(rgb, hand_depth)
