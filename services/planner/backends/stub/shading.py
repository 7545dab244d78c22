"""Materials and lighting of the stub hand: skin tones, sleeves, and the shading of a surface from its normals."""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Material:
    """Albedos, 0..1 sRGB, of the back (dorsal) and palm (volar) sides and of the nails."""

    dorsal: tuple[float, float, float]
    volar: tuple[float, float, float]
    nail: tuple[float, float, float]

    @classmethod
    def cloth(cls, rgb: tuple[float, float, float]) -> "Material":
        return cls(rgb, rgb, rgb)


SKINS: tuple[Material, ...] = (
    Material((0.93, 0.74, 0.64), (0.96, 0.79, 0.72), (0.97, 0.86, 0.83)),
    Material((0.88, 0.66, 0.54), (0.93, 0.74, 0.65), (0.95, 0.82, 0.78)),
    Material((0.78, 0.55, 0.43), (0.87, 0.66, 0.57), (0.90, 0.77, 0.72)),
    Material((0.50, 0.33, 0.26), (0.72, 0.52, 0.45), (0.80, 0.66, 0.62)),
)
"""Light to dark brown skin tones, slightly pink; the palm side is lighter, nails pinker and lighter. (A mid brown
between the last two matched an oak table so closely that MediaPipe lost the hand on it.)"""
SLEEVES: tuple[Material, ...] = tuple(
    Material.cloth(c)
    for c in (
        (0.16, 0.22, 0.38),
        (0.55, 0.56, 0.58),
        (0.90, 0.90, 0.88),
        (0.20, 0.36, 0.26),
        (0.62, 0.16, 0.16),
    )
)
"""Navy, grey, white, green and red shirt sleeves."""


@dataclass(frozen=True)
class Look:
    """How one plan's hand looks, fixed over its stages."""

    skin: Material
    sleeve: Material


LIGHT = np.array([-0.35, -0.8, -0.5]) / np.linalg.norm([-0.35, -0.8, -0.5])
"""Unit direction toward the key light in the camera frame: above, left, in front of the hand."""
AMBIENT, DIFFUSE, SPECULAR = 0.42, 0.58, 0.10
"""Light shares; the highlight is a Blinn lobe of exponent 16."""
NAIL_MIX = 0.75
"""A nail pixel's albedo is this much the nail's, the rest the skin's."""
CREASE_DARKNESS = 0.82
"""Light reaching the skin in a joint crease, relative to elsewhere."""


def shade(
    rx: np.ndarray,
    ry: np.ndarray,
    normal: tuple[np.ndarray, np.ndarray, np.ndarray],
    material: Material,
    weight: np.ndarray | float,
    nail: np.ndarray | None,
    crease: np.ndarray | None,
) -> np.ndarray:
    """uint8 RGB (..., h, w, 3) of blocks of surface with unit `normal` lit by LIGHT (Lambert + Blinn).

    rx (..., 1, w) and ry (..., h, 1) are the blocks' rays (raycast). `weight` blends the albedo from the
    material's dorsal (0) to its volar (1) colour; `nail` marks nail pixels and `crease` joint creases. The
    highlight takes one view direction per block (its mean ray): a block is small next to its distance.
    """
    lx, ly, lz = LIGHT.tolist()
    mx, my = rx.mean(axis=(-2, -1), keepdims=True), ry.mean(axis=(-2, -1), keepdims=True)
    to_eye = -1.0 / np.sqrt(mx * mx + my * my + 1.0)
    hx, hy, hz = lx + mx * to_eye, ly + my * to_eye, lz + to_eye
    h_norm = np.sqrt(hx * hx + hy * hy + hz * hz)
    with np.errstate(invalid="ignore"):
        diffuse = np.clip(normal[0] * lx + normal[1] * ly + normal[2] * lz, 0.0, 1.0)
        gloss = np.clip((normal[0] * hx + normal[1] * hy + normal[2] * hz) / h_norm, 0.0, 1.0)
    for _ in range(4):
        gloss = gloss * gloss
    light = (AMBIENT + DIFFUSE * diffuse) * 255.0
    if crease is not None:
        light = np.where(crease, light * CREASE_DARKNESS, light)
    lit_weight = light * weight
    gloss = gloss * (SPECULAR * 255.0) + 0.5
    rgb = np.empty((*light.shape, 3), np.uint8)
    for c, (d, v, n) in enumerate(zip(material.dorsal, material.volar, material.nail)):
        value = light * d + lit_weight * (v - d)
        if nail is not None:
            value = np.where(nail, value * (1.0 - NAIL_MIX) + light * (n * NAIL_MIX), value)
        with np.errstate(invalid="ignore"):
            rgb[..., c] = np.minimum(value + gloss, 255.0)
    return rgb
