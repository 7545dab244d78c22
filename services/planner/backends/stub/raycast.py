"""Ray intersections with the stub hand's primitives over blocks of pixels.

Rays leave the camera centre (the origin of the camera frame, OpenCV axes) through pixel (u, v) with direction
d = (rx, ry, 1), rx = (u - cx) / fx, ry = (v - cy) / fy, so the ray parameter of a hit is its depth z in meters.
Capsules are intersected P at a time, each over its own block of pixels: `rx` is (P, 1, w) and `ry` (P, h, 1), and
every result broadcasts to (P, h, w). Results are float32.
"""

import numpy as np


def _column(values: np.ndarray) -> np.ndarray:
    """Per-capsule values (P,) as float32 (P, 1, 1), or vectors (P, 3) as three of those, to broadcast over blocks."""
    values = np.asarray(values, dtype=np.float32)
    return values[:, None, None] if values.ndim == 1 else values.T[:, :, None, None]


def capsule_hits(
    rx: np.ndarray,
    ry: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    radius: np.ndarray,
    squash: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """First hit of the rays with capsules of axes a-b (P, 3) (camera frame, m) and radii (P,) (m).

    `squash` = (e (P, 3) unit vectors normal to the axes, k (P,)) flattens each capsule to k times its radius along
    e (an elliptic cross-section): the hit is found in space stretched by 1/k along e, where it is round again.
    Returns depth z (P, h, w) in meters (inf on a miss), the outward unit normal as its three components, and where
    along the axis each hit lies, meters from a toward b (below 0 or beyond the length on the end caps).
    """
    a, b, radius = np.asarray(a, dtype=float), np.asarray(b, dtype=float), np.asarray(radius, dtype=float)
    rz: np.ndarray | float = 1.0
    if squash is not None:
        e, stretch = np.asarray(squash[0], dtype=float), 1.0 / np.asarray(squash[1], dtype=float) - 1.0
        a = a + (stretch * np.einsum("pi,pi->p", a, e))[:, None] * e
        b = b + (stretch * np.einsum("pi,pi->p", b, e))[:, None] * e
        ex, ey, ez = _column(e)
        along = (rx * ex + ry * ey + ez) * _column(stretch)
        rx, ry, rz = rx + along * ex, ry + along * ey, 1.0 + along * ez
    length = np.linalg.norm(b - a, axis=1)
    u = (b - a) / length[:, None]
    w_u = -np.einsum("pi,pi->p", a, u)
    w_perp = -a - w_u[:, None] * u
    ux, uy, uz = _column(u)
    wx, wy, wz = _column(w_perp)
    ax, ay, az = _column(a)
    w_u_, length_, inv_r = _column(w_u), _column(length), _column(1.0 / radius)
    du = rx * ux + ry * uy + rz * uz
    dd = rx * rx + ry * ry + rz * rz
    qa = dd - du * du
    qb = rx * wx + ry * wy + rz * wz
    disc = qb * qb - qa * _column(np.einsum("pi,pi->p", w_perp, w_perp) - radius**2)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-qb - np.sqrt(disc)) / qa
        s = t * du + w_u_
        # A ray that meets the infinite cylinder beyond an end enters that end's sphere first; off the
        # cylinder it misses both spheres, so their NaN (no root) is kept as a miss.
        for end, beyond in ((a, s < 0), (b, s > length_)):
            cx, cy, cz = _column(end)
            dc = rx * cx + ry * cy + rz * cz
            t_cap = (dc - np.sqrt(dc * dc - dd * _column(np.einsum("pi,pi->p", end, end) - radius**2))) / dd
            t = np.where(beyond, t_cap, t)
        t = np.where(t > 0, t, np.float32(np.inf))
        axial = t * du + w_u_
        s = np.clip(axial, 0.0, length_)
        nx, ny, nz = (t * rx - ax - s * ux) * inv_r, (t * ry - ay - s * uy) * inv_r, (t * rz - az - s * uz) * inv_r
        if squash is not None:
            # Normals map back with the transpose of the stretch, which is symmetric.
            along = (nx * ex + ny * ey + nz * ez) * _column(stretch)
            nx, ny, nz = nx + along * ex, ny + along * ey, nz + along * ez
            norm = np.sqrt(nx * nx + ny * ny + nz * nz)
            nx, ny, nz = nx / norm, ny / norm, nz / norm
    return t, (nx, ny, nz), axial


def plane_hits(rx: np.ndarray, ry: np.ndarray, point: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Depth z (h, w) in meters where rays rx (1, w), ry (h, 1) meet the plane through `point` with `normal`.

    inf where the plane is not ahead of the camera.
    """
    denom = rx * float(normal[0]) + ry * float(normal[1]) + float(normal[2])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = float(np.dot(normal, point)) / denom
    return np.where(t > 0, t, np.float32(np.inf)).astype(np.float32)
