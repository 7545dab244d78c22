"""Step 5: self-collision and table collision of every command point, on the URDF's collision models (Pinocchio +
coal), reported per point and in a summary.

Pairs checked: two bodies that can move relative to each other (not on the same joint, not on a joint and its
one of its three nearest ancestors, not both part of the fixed rest of the robot), not two fingers of the end effector,
not disabled by the robot's SRDF, that are apart at the profile's comfortable posture (the meshes of some
neighbours overlap by construction there), and the table against every moving body. The table is a
box whose top face is the table plane, reaching forward from the profile's table front.
"""

from dataclasses import dataclass
from typing import Literal

import coal
import numpy as np
import pinocchio as pin

from services.executor.body import RobotBody
from services.executor.robots.data import robot_file
from shared.schemas.commands import CollisionPair, CollisionReport, PointCollisions

MARGIN = 0.002
"""Bodies closer than this (m) count as colliding: the collision meshes are the URDF's, within a few mm of the
robot's surface, and a command that grazes the table is as wrong as one that touches it."""

TABLE = "table"
TABLE_SIZE = (4.0, 4.0, 0.5)
"""Table box (m): 4 m from its front edge forward and across, 0.5 m thick below the plane."""


@dataclass(frozen=True)
class Scene:
    """The body's collision model with the table added, and the pairs to check."""

    geometry: pin.GeometryModel
    names: tuple[str, ...]  # per geometry: its link ("table" for the table)


def _link(model: pin.Model, geometry: pin.GeometryObject) -> str:
    return model.frames[geometry.parentFrame].name


def _ancestors(parents: list[int], joint: int, levels: int) -> set[int]:
    out: set[int] = set()
    for _ in range(levels):
        joint = parents[joint]
        out.add(joint)
    return out


def _checked(body: RobotBody, a: pin.GeometryObject, b: pin.GeometryObject) -> bool:
    ja, jb = a.parentJoint, b.parentJoint
    parents = body.model.parents
    # A body and its ancestors up to three joints up: between them sit only the short links of a wrist or a
    # shoulder, whose joint limits keep them apart; the URDF's coarse hulls overlap there (G1: wrist roll and wrist
    # yaw links at some wrist pitches; the torso and the shoulder yaw link across the shoulder's pitch and roll
    # links) and would report collisions the robot cannot have.
    related = jb in _ancestors(parents, ja, 3) or ja in _ancestors(parents, jb, 3)
    # Two fingers of the end effector may touch: a gripper's jaws meet when it closes on nothing.
    fingers = body.ee_joints
    return ja != jb and not related and not (ja in fingers and jb in fingers)


def _convex(geometry: pin.GeometryModel) -> pin.GeometryModel:
    """The model with every mesh replaced by its convex hull: GJK on hulls takes microseconds where mesh-mesh
    distances take milliseconds, and a hull errs on the safe side (it is never inside the mesh)."""
    out = geometry.copy()
    for obj in out.geometryObjects:
        if isinstance(obj.geometry, coal.BVHModelBase):
            obj.geometry.buildConvexHull(True, "Qt")
            obj.geometry = obj.geometry.convex
    return out


def build_scene(body: RobotBody, table_height: float) -> Scene:
    """The collision scene of a body over a table at `table_height` (m, z in R)."""
    geometry = _convex(body.collision)
    table = body.profile.table
    length, width, thickness = TABLE_SIZE
    centre = np.array([table.front + length / 2, 0.0, table_height - thickness / 2])
    table_id = geometry.addGeometryObject(
        pin.GeometryObject(TABLE, 0, 0, pin.SE3(np.eye(3), centre), coal.Box(length, width, thickness))
    )
    names = tuple(_link(body.model, g) for g in body.collision.geometryObjects) + (TABLE,)
    rest = _rest_configuration(body)
    data = body.model.createData()
    pin.forwardKinematics(body.model, data, rest)
    objects = list(geometry.geometryObjects)
    for i in range(table_id):
        for j in range(i + 1, table_id):
            if _checked(body, objects[i], objects[j]) and not _touching(body, data, objects[i], objects[j]):
                geometry.addCollisionPair(pin.CollisionPair(i, j))
        if objects[i].parentJoint != 0 and names[i] not in table.resting_links:
            geometry.addCollisionPair(pin.CollisionPair(i, table_id))
    srdf = body.profile.description.srdf
    if srdf is not None:
        pin.removeCollisionPairs(body.model, geometry, str(robot_file(srdf)))
    return Scene(geometry=geometry, names=names)


def _rest_configuration(body: RobotBody) -> np.ndarray:
    return body.configuration(np.array(body.profile.comfortable_q), body.open_command())


def _touching(body: RobotBody, data: pin.Data, a: pin.GeometryObject, b: pin.GeometryObject) -> bool:
    """Whether two bodies are within MARGIN of each other at the posture `data` holds."""
    placement_a = data.oMi[a.parentJoint] * a.placement
    placement_b = data.oMi[b.parentJoint] * b.placement
    result = coal.DistanceResult()
    coal.distance(a.geometry, placement_a, b.geometry, placement_b, coal.DistanceRequest(), result)
    return result.min_distance < MARGIN


class CollisionChecker:
    """Distances of every checked pair at configurations of one body over one table (not thread-safe: one per
    caller)."""

    def __init__(self, body: RobotBody, table_height: float) -> None:
        self.body = body
        self.table_height = table_height
        self.scene = build_scene(body, table_height)
        self._data = body.model.createData()
        self._geometry_data = pin.GeometryData(self.scene.geometry)

    @property
    def pairs_checked(self) -> int:
        return len(self.scene.geometry.collisionPairs)

    def _pair(self, k: int) -> CollisionPair:
        pair = self.scene.geometry.collisionPairs[k]
        return CollisionPair(a=self.scene.names[pair.first], b=self.scene.names[pair.second])

    def check(self, q: np.ndarray) -> PointCollisions:
        """Distances at body configuration q (RobotBody.configuration)."""
        pin.computeDistances(self.body.model, self._data, self.scene.geometry, self._geometry_data, q)
        distances = np.array([r.min_distance for r in self._geometry_data.distanceResults])
        closest = int(np.argmin(distances))
        colliding = sorted(set(np.flatnonzero(distances < MARGIN).tolist()))
        unique: list[CollisionPair] = []
        for k in colliding:
            pair = self._pair(k)
            if pair not in unique:  # a link with several meshes gives the same pair of names more than once
                unique.append(pair)
        return PointCollisions(min_distance=float(distances[closest]), closest=self._pair(closest), collisions=unique)


def collision_report(
    checker: CollisionChecker, configurations: np.ndarray, table_height_source: Literal["request", "profile"]
) -> CollisionReport:
    """The report over body configurations (M, nq), one per command point."""
    points = [checker.check(q) for q in configurations]
    worst = min(range(len(points)), key=lambda i: points[i].min_distance)
    return CollisionReport(
        table_height=checker.table_height,
        table_height_source=table_height_source,
        margin=MARGIN,
        pairs_checked=checker.pairs_checked,
        points=points,
        colliding_points=sum(1 for p in points if p.collisions),
        min_distance=points[worst].min_distance,
        closest=points[worst].closest,
    )
