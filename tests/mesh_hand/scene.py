"""What surrounds the mesh hand: the background texture, the skin and the light, and the held object.

Backgrounds are crops of the bundled tabletop photo (zoomed, mirrored, tinted) or procedural wood and cloth,
made MARGIN_PX larger than the frame on every side so that a turning camera never sees past them.
Skin tones are sRGB reflectances spanning very light to very dark skin (read off the Fitzpatrick / Monk
skin-tone scale swatches); palms are lighter than the back of the hand, most so on dark skin.
"""

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from shared.schemas.common import Intrinsics
from tests.mesh_hand.mesh import Material, Surface
from tests.mesh_hand.renderer import Look, to_linear

TABLETOP = Path(__file__).resolve().parents[2] / "examples" / "tabletop.png"
MARGIN_PX = 64

SKIN_TONES_SRGB = (
    np.array(
        [
            (241, 209, 187),
            (226, 180, 150),
            (205, 150, 115),
            (170, 112, 78),
            (128, 80, 55),
            (88, 56, 40),
        ]
    )
    / 255
)
PALM_SRGB = np.array((236, 190, 170)) / 255
NAIL_SRGB = np.array((238, 212, 205)) / 255
OBJECT_SRGB = (
    np.array([(200, 40, 35), (40, 90, 190), (60, 150, 70), (230, 190, 40), (235, 235, 230), (150, 100, 60)]) / 255
)


def _noise(rng: np.random.Generator, shape: tuple[int, int], cells: int) -> np.ndarray:
    """Smooth value noise in -1..1 with about `cells` features across the longer side."""
    small = rng.uniform(-1, 1, (max(2, cells * shape[0] // max(shape)), max(2, cells * shape[1] // max(shape))))
    return cv2.resize(small, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)


def _tabletop(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    image = cv2.cvtColor(cv2.imread(str(TABLETOP)), cv2.COLOR_BGR2RGB).astype(float) / 255
    zoom = rng.uniform(1.0, 1.3)
    height, width = image.shape[:2]
    crop_h, crop_w = int(height / zoom), int(width / zoom)
    top, left = rng.integers(0, height - crop_h + 1), rng.integers(0, width - crop_w + 1)
    crop = image[top : top + crop_h, left : left + crop_w]
    if rng.random() < 0.5:
        crop = crop[:, ::-1]
    tint = rng.uniform(0.8, 1.15, 3)
    return np.clip(cv2.resize(crop, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR) * tint, 0, 1)


def _wood(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    h, w = shape
    y, x = np.mgrid[0:h, 0:w].astype(float)
    angle = rng.uniform(-0.4, 0.4)
    along = x * np.cos(angle) + y * np.sin(angle)
    across = -x * np.sin(angle) + y * np.cos(angle)
    rings = np.sin(across / rng.uniform(4, 9) + 6 * _noise(rng, shape, 6) + 0.01 * along)
    planks = (np.floor(across / rng.uniform(90, 160)) % 2) * 0.08
    base = rng.uniform([0.45, 0.28, 0.14], [0.7, 0.48, 0.3])
    shade = 0.85 + 0.12 * rings + planks + 0.05 * _noise(rng, shape, 40)
    return np.clip(base * shade[..., None], 0, 1)


def _cloth(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    h, w = shape
    y, x = np.mgrid[0:h, 0:w].astype(float)
    period = rng.uniform(3, 6)
    weave = 0.5 + 0.25 * (np.sin(x / period * np.pi) * np.sin(y / period * np.pi))
    base = rng.uniform(0.15, 0.85, 3)
    shade = 0.8 + 0.25 * weave + 0.1 * _noise(rng, shape, 8)
    return np.clip(base * shade[..., None], 0, 1)


def background(rng: np.random.Generator, width: int, height: int) -> np.ndarray:
    """(height + 2 MARGIN_PX, width + 2 MARGIN_PX, 3) linear RGB texture around the first frame's view."""
    shape = (height + 2 * MARGIN_PX, width + 2 * MARGIN_PX)
    kind = rng.choice(["tabletop", "tabletop", "wood", "cloth"])
    srgb = {"tabletop": _tabletop, "wood": _wood, "cloth": _cloth}[kind](rng, shape)
    return to_linear(srgb)


def view_background(texture: np.ndarray, k: Intrinsics, camera: Rotation, width: int, height: int) -> np.ndarray:
    """The texture as the camera turned by `camera` (in S) sees it: a ray through pixel x of this frame is
    the ray through K R K^-1 x of the first frame."""
    km = np.array([[k.fx, 0, k.cx], [0, k.fy, k.cy], [0, 0, 1.0]])
    shift = np.array([[1, 0, MARGIN_PX], [0, 1, MARGIN_PX], [0, 0, 1.0]])
    to_texture = shift @ km @ camera.as_matrix() @ np.linalg.inv(km)
    return cv2.warpPerspective(
        texture.astype(np.float32),
        to_texture,
        (width, height),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REFLECT,
    )


def look(rng: np.random.Generator, light_in_s: np.ndarray) -> Look:
    """A random skin tone and object colour under a light travelling along `light_in_s` (S)."""
    tone = int(rng.integers(len(SKIN_TONES_SRGB)))
    skin = SKIN_TONES_SRGB[tone]
    palm = skin + (PALM_SRGB - skin) * (0.15 + 0.35 * tone / (len(SKIN_TONES_SRGB) - 1))
    nail = skin + (NAIL_SRGB - skin) * 0.55
    # Rows in Material's order.
    albedo = to_linear(np.stack([skin, palm, nail, OBJECT_SRGB[rng.integers(len(OBJECT_SRGB))]]))
    return Look(
        albedo=albedo,
        shininess=np.array([18.0, 12.0, 60.0, 30.0]),
        specular=np.array([0.06, 0.04, 0.25, 0.15]),
        light=light_in_s,
        ambient=rng.uniform(0.25, 0.4),
        wrap=0.3,
    )


def light_direction(rng: np.random.Generator, up: np.ndarray) -> np.ndarray:
    """A key light from above, leaning left or right and toward or away from the camera (unit, S, the way it
    travels)."""
    lean = np.array([rng.uniform(-0.8, 0.8), 0.0, rng.uniform(-0.6, 0.4)])
    source = up + lean - np.dot(lean, up) * up
    return -source / np.linalg.norm(source)


@dataclass(frozen=True)
class HeldObject:
    surface: Surface
    """In the object's own frame."""
    kind: str


def held_object(rng: np.random.Generator, width: float) -> HeldObject:
    """A box or an upright cylinder `width` meters across its object-frame x axis (the pinch axis), z up."""
    height = rng.uniform(0.05, 0.09)
    if rng.random() < 0.5:
        mesh = trimesh.creation.box([width, rng.uniform(0.035, 0.06), height])
        kind = "box"
    else:
        mesh = trimesh.creation.cylinder(radius=width / 2, height=height, sections=40)
        kind = "cylinder"
    # Flat faces are shaded flat (the face normal at every corner), a cylinder's side round.
    mesh.unmerge_vertices()
    normals = np.repeat(mesh.face_normals, 3, axis=0)
    if kind == "cylinder":
        side = np.abs(normals[:, 2]) < 0.5
        radial = mesh.vertices[side] * [1, 1, 0]
        normals[side] = radial / np.linalg.norm(radial, axis=1, keepdims=True)
    return HeldObject(
        Surface(
            np.asarray(mesh.vertices, float), np.asarray(mesh.faces), normals, np.full(len(mesh.faces), Material.OBJECT)
        ),
        kind,
    )
