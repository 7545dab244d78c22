"""The mesh hand's surface: one rigid mesh per bone (palm, thumb and finger phalanges, forearm), built once per hand
size in its bone's frame, and a thenar hull rebuilt per pose between the palm and the moving thumb.

Phalanges are frusta with rounded ends (a profile revolved about the bone, flattened front to back), so
neighbouring bones overlap into knuckles; the palm is the convex hull of cross-sections from the wrist to the
knuckle row. Every face carries a material (Material) the renderer shades it with. Meters, bone frames of
tests.mesh_hand.kinematics.
"""

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import trimesh

from tests.mesh_hand.anatomy import HandDimensions
from tests.mesh_hand.kinematics import FINGERS, HandState

SECTIONS = 24
"""Facets around a bone."""
FOREARM_M = 0.3
"""Length of forearm drawn behind the wrist."""


class Material(IntEnum):
    DORSAL_SKIN = 0
    PALMAR_SKIN = 1
    NAIL = 2
    OBJECT = 3


@dataclass(frozen=True)
class Surface:
    """Triangles with per-vertex normals and a material per face, in one frame."""

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    materials: np.ndarray

    def moved(self, transform: np.ndarray) -> "Surface":
        r, t = transform[:3, :3], transform[:3, 3]
        return Surface(self.vertices @ r.T + t, self.faces, self.normals @ r.T, self.materials)

    @staticmethod
    def join(parts: list["Surface"]) -> "Surface":
        offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
        return Surface(
            np.concatenate([p.vertices for p in parts]),
            np.concatenate([p.faces + o for p, o in zip(parts, offsets)]),
            np.concatenate([p.normals for p in parts]),
            np.concatenate([p.materials for p in parts]),
        )


def _surface(mesh: trimesh.Trimesh, materials: np.ndarray) -> Surface:
    return Surface(
        np.asarray(mesh.vertices, float), np.asarray(mesh.faces), np.asarray(mesh.vertex_normals, float), materials
    )


def _skin(palmar: np.ndarray) -> np.ndarray:
    return np.where(palmar, Material.PALMAR_SKIN, Material.DORSAL_SKIN)


def bone_mesh(length: float, r0: float, r1: float, flatten: float = 0.85) -> trimesh.Trimesh:
    """A frustum from radius r0 at y=0 to r1 at y=length with hemispherical ends, its z (front-back) extent scaled
    by `flatten`."""
    a = np.linspace(-np.pi / 2, 0, 7)
    b = np.linspace(0, np.pi / 2, 7)[1:]
    profile = np.concatenate(
        [np.column_stack([r0 * np.cos(a), r0 * np.sin(a)]), np.column_stack([r1 * np.cos(b), length + r1 * np.sin(b)])]
    )
    profile[0, 0] = profile[-1, 0] = 0.0
    mesh = trimesh.creation.revolve(profile, sections=SECTIONS)
    # revolve's axis is z: turn it onto y (x stays, z = -old y) and flatten the new z.
    mesh.apply_transform(np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -flatten, 0, 0], [0, 0, 0, 1]], float))
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _phalanx(length: float, r0: float, r1: float, nail: bool) -> Surface:
    mesh = bone_mesh(length, r0, r1)
    centers = mesh.triangles_center
    materials = _skin(centers[:, 2] > 0.25 * r0)
    if nail:
        # The nail covers the back (-z) of the distal phalanx's outer half.
        on_nail = (centers[:, 2] < -0.3 * r1) & (centers[:, 1] > 0.45 * length) & (centers[:, 1] < length)
        materials = np.where(on_nail, Material.NAIL, materials)
    return _surface(mesh, materials)


def _ellipse(center: np.ndarray, half_x: float, half_z: float, count: int = 20) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, count, endpoint=False)
    return center + np.column_stack([half_x * np.cos(a), np.zeros(count), half_z * np.sin(a)])


def _sphere_points(center: np.ndarray, radius: float) -> np.ndarray:
    return center + radius * trimesh.creation.icosphere(subdivisions=1).vertices


def palm_mesh(dims: HandDimensions) -> Surface:
    """The palm in the hand frame: from the wrist's oval to the knuckles, thickest under the middle knuckle."""
    b = dims.breadth
    reach = dims.knuckles["middle"][1]
    rings = [
        _ellipse(np.array([0.02 * b, 0.0, 0.02 * b]), 0.31 * b, 0.19 * b),
        _ellipse(np.array([0.02 * b, 0.3 * reach, 0.03 * b]), 0.42 * b, 0.2 * b),
        _ellipse(np.array([0.0, 0.65 * reach, 0.03 * b]), 0.47 * b, 0.19 * b),
    ]
    knuckles = [_sphere_points(dims.knuckles[n], 1.15 * dims.finger_radius[n]) for n in FINGERS]
    mesh = trimesh.convex.convex_hull(np.concatenate(rings + knuckles))
    return _surface(mesh, _skin(mesh.triangles_center[:, 2] > 0.06 * b))


def thenar_mesh(dims: HandDimensions, state: HandState) -> Surface:
    """The ball of the thumb, in the hand frame of the posed `state`: a hull from the palm's heel to the thumb's
    metacarpal wherever the CMC has turned it."""
    b = dims.breadth
    thumb = state.bones["thumb1"]
    along = thumb[:3, 3] + thumb[:3, 1] * np.array([[0.15], [0.55]]) * dims.thumb_bones[0]
    points = np.concatenate(
        [_sphere_points(p, 1.05 * dims.thumb_radius) for p in along]
        + [
            _sphere_points(np.array([0.2 * b, 0.12 * dims.length, 0.06 * b]), 0.17 * b),
            _sphere_points(dims.knuckles["index"] + [-0.05 * b, -0.12 * b, 0.06 * b], 0.12 * b),
        ]
    )
    hull = trimesh.convex.convex_hull(points)
    return _surface(hull, np.full(len(hull.faces), Material.PALMAR_SKIN))


@dataclass(frozen=True)
class HandMeshes:
    """The rigid parts of one hand, each in its own frame."""

    palm: Surface
    forearm: Surface
    bones: dict[str, Surface]
    """Bone name (as HandState.bones) -> its mesh in the bone frame."""


def build_hand_meshes(dims: HandDimensions) -> HandMeshes:
    bones: dict[str, Surface] = {}
    for name in FINGERS:
        r = dims.finger_radius[name]
        radii = (r, 0.9 * r, 0.82 * r, 0.7 * r)
        for k, length in enumerate(dims.finger_bones[name]):
            end = length - radii[k + 1] if k == 2 else length
            bones[f"{name}{k + 1}"] = _phalanx(end, radii[k], radii[k + 1], nail=k == 2)
    t = dims.thumb_radius
    radii = (t, 0.85 * t, 0.8 * t, 0.7 * t)
    for k, length in enumerate(dims.thumb_bones):
        end = length - radii[k + 1] if k == 2 else length
        bones[f"thumb{k + 1}"] = _phalanx(end, radii[k], radii[k + 1], nail=k == 2)
    arm = bone_mesh(FOREARM_M, 0.3 * dims.breadth, 0.38 * dims.breadth, flatten=0.7)
    # The forearm leaves the wrist backward: turn the bone's +y onto -y about z.
    arm.apply_transform(trimesh.transformations.rotation_matrix(np.pi, [0, 0, 1]))
    arm.apply_translation([0.02 * dims.breadth, 0.02 * dims.breadth, 0.02 * dims.breadth])
    forearm = _surface(arm, _skin(arm.triangles_center[:, 2] > 0.1 * dims.breadth))
    return HandMeshes(palm_mesh(dims), forearm, bones)


def posed_hand(meshes: HandMeshes, dims: HandDimensions, state: HandState, hand_to_camera: np.ndarray) -> Surface:
    """The whole hand surface of `state` in the camera frame; `hand_to_camera` is the hand frame's 4x4 pose."""
    parts = [meshes.palm, meshes.forearm, thenar_mesh(dims, state)]
    parts = [p.moved(hand_to_camera) for p in parts]
    parts += [meshes.bones[name].moved(hand_to_camera @ frame) for name, frame in state.bones.items()]
    return Surface.join(parts)
