"""The robot's visual meshes for the replay: the URDF's mesh files loaded with trimesh (the Inspire fingers'
capsules and other primitives made with it), one colour per mesh, decimated to a triangle budget."""

from functools import cache

import coal
import numpy as np
import pinocchio as pin
import trimesh

from services.executor.body import load_body


def _primitive(shape: coal.CollisionGeometry) -> trimesh.Trimesh:
    if isinstance(shape, coal.Box):
        return trimesh.creation.box(extents=2 * np.asarray(shape.halfSide))
    if isinstance(shape, coal.Capsule):
        return trimesh.creation.capsule(height=2 * shape.halfLength, radius=shape.radius)
    if isinstance(shape, coal.Cylinder):
        return trimesh.creation.cylinder(radius=shape.radius, height=2 * shape.halfLength)
    if isinstance(shape, coal.Sphere):
        return trimesh.creation.icosphere(radius=shape.radius)
    raise ValueError(f"no mesh for a {type(shape).__name__} visual")


def _colour(mesh: trimesh.Trimesh, obj: pin.GeometryObject) -> np.ndarray:
    """RGBA uint8: the mesh file's material colour where it has one (the Panda's COLLADA files), else the URDF's."""
    material = getattr(mesh.visual, "material", None)
    if material is not None and getattr(material, "main_color", None) is not None:
        return np.asarray(material.main_color, dtype=np.uint8)
    return (np.asarray(obj.meshColor) * 255).round().astype(np.uint8)


def _meshes(obj: pin.GeometryObject) -> list[trimesh.Trimesh]:
    """The visual's meshes in its geometry frame, one colour each: its mesh file, or a primitive."""
    if not obj.meshPath or obj.meshPath in ("BOX", "CYLINDER", "CAPSULE", "SPHERE"):
        meshes = [_primitive(obj.geometry)]
    else:
        loaded = trimesh.load(obj.meshPath)
        meshes = loaded.dump() if isinstance(loaded, trimesh.Scene) else [loaded]
    out = []
    for mesh in meshes:
        colour = _colour(mesh, obj)
        mesh = trimesh.Trimesh(mesh.vertices * np.asarray(obj.meshScale), mesh.faces)
        # Outward normals: some COLLADA files wind their faces inconsistently, which lights them from inside.
        trimesh.repair.fix_normals(mesh)
        mesh.visual.face_colors = colour
        out.append(mesh)
    return out


FACE_BUDGET = 20_000
"""Triangles per robot after decimation: the visual meshes have 135k (Panda) and 340k (G1) triangles, more than a
832x480 frame shows, and a software rasteriser's time grows with them."""

MIN_FACES = 64


def _decimated(mesh: trimesh.Trimesh, ratio: float) -> trimesh.Trimesh:
    target = max(MIN_FACES, int(len(mesh.faces) * ratio))
    if target >= len(mesh.faces):
        return mesh
    colour = mesh.visual.face_colors[0]
    out = mesh.simplify_quadric_decimation(face_count=target)
    out.visual.face_colors = colour
    return out


@cache
def robot_meshes(robot: str) -> tuple[tuple[str, tuple[trimesh.Trimesh, ...]], ...]:
    """Per visual geometry object of a robot: its name and its meshes, decimated to FACE_BUDGET triangles in all;
    loaded once per process."""
    body = load_body(robot)
    loaded = [(obj.name, _meshes(obj)) for obj in body.visual.geometryObjects]
    total = sum(len(m.faces) for _, meshes in loaded for m in meshes)
    ratio = min(1.0, FACE_BUDGET / total)
    # One mesh per object: pyrender's cost per draw call (uniforms set from Python) exceeds its cost per triangle.
    return tuple((name, (trimesh.util.concatenate([_decimated(m, ratio) for m in meshes]),)) for name, meshes in loaded)
