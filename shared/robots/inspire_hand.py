"""The Inspire RH56DFX right hand: kinematics, motor mapping and a URDF generated from them.

The kinematic facts (joint origins, axes, limits, mimic ratios) are transcribed from the MIT-licensed dex-urdf
description of the hand; the link geometry here is a few primitives for the palm only (no meshes).

Frames (meters, radians):
- `base`: the mounting face. Fingers point along +z, the palm faces +x.
- `hand_base_link`: the hand's own frame, `base` rotated by rpy (-pi/2, 0, pi): fingers along -y, the palm faces -x
  (every finger flexes toward -x), the index finger at -z and the pinky at +z.
- `<finger>_tip`: fixed frames at the finger pads.

Actuation: 6 motors drive 12 joints; each finger's intermediate (and the thumb's distal) joint is a mimic of its
proximal joint. Motor order (the hand's register order): pinky, ring, middle, index, thumb bend, thumb rotation.
Normalised command = clip((max - q) / (max - min), 0, 1): 1 is open, 0 is closed; some firmware takes
round(1000 x command) in 0..1000.

    python -m shared.robots.inspire_hand PATH   # writes the URDF to PATH
"""

import sys
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Mimic:
    """q = multiplier * q_driver + offset (radians)."""

    joint: str
    multiplier: float
    offset: float


@dataclass(frozen=True)
class Joint:
    """One URDF joint. `xyz` (m) and `rpy` (rad) place the child in the parent frame; limits in radians."""

    name: str
    parent: str
    child: str
    xyz: Vec3
    rpy: Vec3
    axis: Vec3 | None = None
    lower: float = 0.0
    upper: float = 0.0
    mimic: Mimic | None = None

    @property
    def fixed(self) -> bool:
        return self.axis is None


@dataclass(frozen=True)
class Box:
    """A collision box in a link frame: size (m) and origin."""

    link: str
    size: Vec3
    xyz: Vec3
    rpy: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Cylinder:
    """A collision cylinder (axis along its local z) in a link frame."""

    link: str
    radius: float
    length: float
    xyz: Vec3
    rpy: Vec3 = (0.0, 0.0, 0.0)


# Joint velocity limit of every finger joint in the source description (rad/s); the effort there is a placeholder.
JOINT_VELOCITY = 0.5

# A finger's intermediate joint follows its proximal joint: q_i = 1.06399 q_p - 0.04545 (rad).
FINGER_MIMIC_MULTIPLIER, FINGER_MIMIC_OFFSET = 1.06399, -0.04545

RIGHT_JOINTS: tuple[Joint, ...] = (
    Joint("base_joint", "base", "hand_base_link", (0.0, 0.0, 0.0), (-1.57079, 0.0, 3.14159)),
    Joint(
        "thumb_proximal_yaw_joint",
        "hand_base_link",
        "thumb_proximal_base",
        (-0.01696, -0.0691, -0.02045),
        (1.5708, -1.5708, 0.0),
        (0.0, 0.0, -1.0),
        0.0,
        1.308,
    ),
    Joint(
        "thumb_proximal_pitch_joint",
        "thumb_proximal_base",
        "thumb_proximal",
        (-0.0088099, 0.010892, -0.00925),
        (1.5708, 0.0, 2.8587),
        (0.0, 0.0, 1.0),
        0.0,
        0.6,
    ),
    Joint(
        "thumb_intermediate_joint",
        "thumb_proximal",
        "thumb_intermediate",
        (0.04407, 0.034553, -0.0008),
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 1.0),
        0.0,
        0.8,
        Mimic("thumb_proximal_pitch_joint", 1.334, 0.0),
    ),
    Joint(
        "thumb_distal_joint",
        "thumb_intermediate",
        "thumb_distal",
        (0.020248, 0.010156, -0.0012),
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 1.0),
        0.0,
        0.4,
        Mimic("thumb_proximal_pitch_joint", 0.667, 0.0),
    ),
    Joint(
        "index_proximal_joint",
        "hand_base_link",
        "index_proximal",
        (0.00028533, -0.13653, -0.032268),
        (-3.1067, 0.0, 0.0),
        (0.0, 0.0, 1.0),
        0.0,
        1.47,
    ),
    Joint(
        "index_intermediate_joint",
        "index_proximal",
        "index_intermediate",
        (-0.0026138, 0.032026, -0.001),
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 1.0),
        -0.04545,
        1.56,
        Mimic("index_proximal_joint", FINGER_MIMIC_MULTIPLIER, FINGER_MIMIC_OFFSET),
    ),
    Joint(
        "middle_proximal_joint",
        "hand_base_link",
        "middle_proximal",
        (0.00028533, -0.1371, -0.01295),
        (-3.1416, 0.0, 0.0),
        (0.0, 0.0, 1.0),
        0.0,
        1.47,
    ),
    Joint(
        "middle_intermediate_joint",
        "middle_proximal",
        "middle_intermediate",
        (-0.0024229, 0.032041, -0.001),
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 1.0),
        -0.04545,
        1.56,
        Mimic("middle_proximal_joint", FINGER_MIMIC_MULTIPLIER, FINGER_MIMIC_OFFSET),
    ),
    Joint(
        "ring_proximal_joint",
        "hand_base_link",
        "ring_proximal",
        (0.00028533, -0.13691, 0.0062872),
        (3.0892, 0.0, 0.0),
        (0.0, 0.0, 1.0),
        0.0,
        1.47,
    ),
    Joint(
        "ring_intermediate_joint",
        "ring_proximal",
        "ring_intermediate",
        (-0.0024229, 0.032041, -0.001),
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 1.0),
        -0.04545,
        1.56,
        Mimic("ring_proximal_joint", FINGER_MIMIC_MULTIPLIER, FINGER_MIMIC_OFFSET),
    ),
    Joint(
        "pinky_proximal_joint",
        "hand_base_link",
        "pinky_proximal",
        (0.00028533, -0.13571, 0.025488),
        (3.0369, 0.0, 0.0),
        (0.0, 0.0, 1.0),
        0.0,
        1.47,
    ),
    Joint(
        "pinky_intermediate_joint",
        "pinky_proximal",
        "pinky_intermediate",
        (-0.0024229, 0.032041, -0.001),
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 1.0),
        -0.04545,
        1.56,
        Mimic("pinky_proximal_joint", FINGER_MIMIC_MULTIPLIER, FINGER_MIMIC_OFFSET),
    ),
    Joint("thumb_tip_joint", "thumb_distal", "thumb_tip", (0.0202, 0.0140, -0.006), (0.0, 0.0, 0.0)),
    Joint("index_tip_joint", "index_intermediate", "index_tip", (-0.0008, 0.045, -0.005), (0.0, 0.0, 0.0)),
    Joint("middle_tip_joint", "middle_intermediate", "middle_tip", (-0.001, 0.048, -0.005), (0.0, 0.0, 0.0)),
    Joint("ring_tip_joint", "ring_intermediate", "ring_tip", (-0.0008, 0.045, -0.005), (0.0, 0.0, 0.0)),
    Joint("pinky_tip_joint", "pinky_intermediate", "pinky_tip", (-0.0008, 0.037, -0.005), (0.0, 0.0, 0.0)),
)

# The palm as the source description's collision primitives (the fingers have none here).
RIGHT_COLLISION: tuple[Box | Cylinder, ...] = (
    Cylinder("hand_base_link", 0.028, 0.0278, (0.0, -0.0136, 0.0), (1.57079, 0.0, 0.0)),
    Box("hand_base_link", (0.0391, 0.0202, 0.0574), (-0.0032, -0.038, 0.0)),
    Box("hand_base_link", (0.0391, 0.04, 0.0814), (-0.0032, -0.0682, 0.0)),
    Box("hand_base_link", (0.0322, 0.04, 0.0814), (0.0, -0.1081, 0.0)),
)

ROOT_LINK = "base"
HAND_LINK = "hand_base_link"
TIP_LINKS = ("thumb_tip", "index_tip", "middle_tip", "ring_tip", "pinky_tip")

MOTOR_NAMES = ("pinky", "ring", "middle", "index", "thumb_bend", "thumb_rotation")
"""The 6 actuators in the hand's register order."""

MOTOR_JOINTS = (
    "pinky_proximal_joint",
    "ring_proximal_joint",
    "middle_proximal_joint",
    "index_proximal_joint",
    "thumb_proximal_pitch_joint",
    "thumb_proximal_yaw_joint",
)
"""The joint each motor drives, in motor order."""

MOTOR_RANGES: tuple[tuple[float, float], ...] = (
    (0.0, 1.7),
    (0.0, 1.7),
    (0.0, 1.7),
    (0.0, 1.7),
    (0.0, 0.5),
    (-0.1, 1.3),
)
"""Joint range (rad) that a motor's command 1..0 spans, in motor order: fingers 0..1.7, thumb bend 0..0.5,
thumb rotation -0.1..1.3. These are the actuator's ranges, a little wider than the URDF joint limits."""

COMMAND_SCALE = 1000
"""Firmware command units per normalised unit (0..1000)."""


def joints(side: str = "right") -> tuple[Joint, ...]:
    """The joints of one hand. Only the right hand is described; the left is not a plain mirror."""
    if side != "right":
        raise ValueError(f"only the right Inspire hand is described, got side {side!r}")
    return RIGHT_JOINTS


def actuated_joints(side: str = "right") -> tuple[Joint, ...]:
    """The movable joints without a mimic: one per motor."""
    return tuple(j for j in joints(side) if not j.fixed and j.mimic is None)


def motor_command(joint_angle: float, motor: int) -> float:
    """Normalised command in [0, 1] (1 open) for the angle (rad) of the joint driven by motor `motor`."""
    lower, upper = MOTOR_RANGES[motor]
    return min(1.0, max(0.0, (upper - joint_angle) / (upper - lower)))


def joint_angle(command: float, motor: int) -> float:
    """Joint angle (rad) that motor `motor` reaches for a normalised command in [0, 1]."""
    lower, upper = MOTOR_RANGES[motor]
    return upper - min(1.0, max(0.0, command)) * (upper - lower)


def motor_commands(angles: dict[str, float]) -> list[float]:
    """Normalised commands in motor order from joint angles (rad) keyed by joint name (proximal joints)."""
    return [motor_command(angles[name], i) for i, name in enumerate(MOTOR_JOINTS)]


def raw_command(command: float) -> int:
    """Firmware units 0..1000 of a normalised command."""
    return round(COMMAND_SCALE * min(1.0, max(0.0, command)))


def _v(values: Vec3) -> str:
    return " ".join(repr(float(v)) for v in values)


def _origin(xyz: Vec3, rpy: Vec3) -> str:
    return f'<origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>'


def _geometry(shape: Box | Cylinder) -> str:
    if isinstance(shape, Box):
        return f'<box size="{_v(shape.size)}"/>'
    return f'<cylinder radius="{shape.radius!r}" length="{shape.length!r}"/>'


def urdf(side: str = "right", name: str = "inspire_hand_right") -> str:
    """URDF text of the hand, generated from the description above."""
    js = joints(side)
    links = [ROOT_LINK] + [j.child for j in js]
    out = ['<?xml version="1.0" encoding="utf-8"?>', f"<robot name={quoteattr(name)}>"]
    for link in links:
        shapes = [s for s in RIGHT_COLLISION if s.link == link]
        if not shapes:
            out.append(f"  <link name={quoteattr(link)}/>")
            continue
        out.append(f"  <link name={quoteattr(link)}>")
        for s in shapes:
            out.append(f"    <collision>{_origin(s.xyz, s.rpy)}<geometry>{_geometry(s)}</geometry></collision>")
        out.append("  </link>")
    for j in js:
        kind = "fixed" if j.fixed else "revolute"
        out.append(f"  <joint name={quoteattr(j.name)} type={quoteattr(kind)}>")
        out.append(f"    <parent link={quoteattr(j.parent)}/>")
        out.append(f"    <child link={quoteattr(j.child)}/>")
        out.append(f"    {_origin(j.xyz, j.rpy)}")
        if j.axis is not None:
            out.append(f'    <axis xyz="{_v(j.axis)}"/>')
            out.append(
                f'    <limit lower="{j.lower!r}" upper="{j.upper!r}" effort="1.0" velocity="{JOINT_VELOCITY!r}"/>'
            )
        if j.mimic is not None:
            out.append(
                f'    <mimic joint={quoteattr(j.mimic.joint)} multiplier="{j.mimic.multiplier!r}" '
                f'offset="{j.mimic.offset!r}"/>'
            )
        out.append("  </joint>")
    out.append("</robot>")
    return "\n".join(out) + "\n"


def write_urdf(path: Path, side: str = "right") -> Path:
    """Write the URDF to `path` (atomically) and return it; for tools that need a file (dex-retargeting)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(path.suffix + ".partial")
    partial.write_text(urdf(side))
    partial.replace(path)
    return path


if __name__ == "__main__":
    print(write_urdf(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("inspire_hand_right.urdf")))
