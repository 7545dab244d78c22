"""The typed robot profile: everything the executor needs to know about one robot, in one object."""

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from shared.schemas.common import Calibration, HandSide


@dataclass(frozen=True)
class ParallelGripper:
    """A parallel-jaw gripper commanded by its opening width, from the trajectory's `retargeting.gripper.width`."""

    max_width: float  # m, fully open; commands are clipped to 0..max_width
    finger_joints: tuple[str, ...]  # prismatic joints, each at width / 2: what the replay and collision checks move


@dataclass(frozen=True)
class InspireHand:
    """The 6-motor Inspire hand, commanded from the trajectory's `retargeting.dexterous.motor_commands`."""

    motor_names: tuple[str, ...]  # the hand's motor order; incoming commands are reordered to it by name
    hand: str  # the `retargeting.dexterous.hand` value this hand takes ("inspire_right")


EndEffector = ParallelGripper | InspireHand


@dataclass(frozen=True)
class Description:
    """Where the robot's model comes from, as commands.json names it."""

    urdf_name: str  # the URDF's <robot name>
    urdf: str  # path inside the package
    package: str  # the distribution that ships it (its version is read from the installed package)
    attachments: tuple[str, ...] = ()  # what the executor adds to the URDF
    srdf: str | None = None  # path in the package of an SRDF whose disabled collision pairs are not checked


@dataclass(frozen=True)
class Table:
    """The default table: a plane at `height` (m, R's z) under the workspace, from `front` (m, R's x) forward; a
    request's `table_height` moves it up or down. Links resting on it (`resting_links`) are not checked."""

    height: float
    front: float
    resting_links: tuple[str, ...] = ()


CAMERA_ROTATION = ((0.0, 0.0, 1.0), (-1.0, 0.0, 0.0), (0.0, -1.0, 0.0))
"""Camera axes in R for a level camera looking along the robot's +x: image right = robot -y, image down = robot -z
(camera forward = robot +x). The reference implementation uses this rotation from camera to G1. A stub-plan (and a
typical tabletop) camera is pitched down, but the pitch is unknown without a calibration and guessing it would tilt
"up"; the exact stub paths reach all their waypoints on both robots with the level rotation."""

YAWS = (0.0, np.radians(20.0), np.radians(-20.0))
"""Yaws (rad, about R's vertical z) of the camera tried by a default calibration, the level one first. Without a
calibration the camera's heading relative to the robot is unknown; turning it about the vertical keeps "up" up (a
lift stays a lift), and 20 degrees is about the spread of where a person filming a table stands."""

SHIFTS = ((0.0, 0.0, 0.0), (0.05, 0.0, 0.0), (-0.05, 0.0, 0.0), (0.0, 0.0, 0.05), (0.0, 0.0, -0.05))
"""Offsets (m, R) of the path's centre from the profile's `centre` tried by a default calibration, none first:
5 cm nearer and farther along R's x (the camera's depth for yaw 0, which a monocular extractor measures worst) and
up and down (z)."""


@dataclass(frozen=True)
class AnchoredCalibration:
    """Default camera-to-robot transforms when a request gives none: the camera's rotation turned by each of `yaws`
    about R's vertical axis, and the translation that puts the median wrist position of the trajectory (per axis,
    robust to frames the extractor got wrong) at `centre` plus each of `shifts`. The camera's true pose is unknown
    without a calibration; anchoring keeps the motion's shape and centres it where the arm has room on every side
    (anchoring the first wrist instead would leave the whole reach on one side of it). The executor keeps the
    first placement, in this order (yaw-major), that reaches every waypoint clear of collisions, else the clear one
    that reaches the most, else the one that reaches the most."""

    centre: tuple[float, float, float]  # m, R: where the path's median wrist position goes
    rotation: tuple[tuple[float, float, float], ...] = CAMERA_ROTATION  # M at yaw 0: p_R = M p_C0 + t
    yaws: tuple[float, ...] = YAWS  # rad
    shifts: tuple[tuple[float, float, float], ...] = SHIFTS  # m, R

    def candidates(self, wrist_positions_c0: np.ndarray) -> list[Calibration]:
        """The calibrations to try, in order, for a trajectory with these wrist positions (N, 3) in C0 (m)."""
        median = np.median(np.asarray(wrist_positions_c0, dtype=float), axis=0)
        level = np.asarray(self.rotation, dtype=float)
        out = []
        for yaw in self.yaws:
            m = Rotation.from_euler("z", yaw).as_matrix() @ level
            for shift in self.shifts:
                t = np.asarray(self.centre) + np.asarray(shift) - m @ median
                out.append(Calibration(rotation=m.tolist(), translation=t.tolist()))
        return out


@dataclass(frozen=True)
class RobotProfile:
    """One robot. Joint vectors are in `joint_names` order; angles in rad, times in s."""

    name: str  # registry key, as in requests and in commands.json
    build_model: Callable[[], pin.Model]  # the full kinematic model from files (called once per process)
    # The same model with its collision and visual geometry; takes the folder that `package://` mesh paths are in.
    build_body: Callable[[str], tuple[pin.Model, pin.GeometryModel, pin.GeometryModel]]
    base_frame: str  # the robot frame R: calibration and commands are expressed in it
    ee_frame: str  # the frame that follows the human wrist
    joint_names: tuple[str, ...]  # the commanded joints, in command order; every other joint is locked
    lower: tuple[float, ...]  # position limits, rad
    upper: tuple[float, ...]
    max_velocity: tuple[float, ...]  # rad/s
    max_acceleration: tuple[float, ...]  # rad/s^2
    control_hz: float  # rate of the emitted trajectory points
    default_calibration: AnchoredCalibration
    wrist_to_ee: pin.SE3  # pose of the end-effector frame in the human palm frame (shared.geometry.palm_frame)
    comfortable_q: tuple[float, ...]  # posture the IK pulls toward in its null space and seeds from
    end_effector: EndEffector
    hand_sides: tuple[HandSide, ...]  # human hands whose palm frame maps onto this end effector
    description: Description
    table: Table
    locked_positions: Mapping[str, float] = field(default_factory=dict)  # rad; other locked joints stay at 0

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        for name in ("lower", "upper", "max_velocity", "max_acceleration", "comfortable_q"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"profile {self.name}: {name} needs {n} values, got {len(getattr(self, name))}")
        if not all(lo < hi for lo, hi in zip(self.lower, self.upper)):
            raise ValueError(f"profile {self.name}: every lower limit must be below its upper limit")
        if not all(lo <= q <= hi for lo, q, hi in zip(self.lower, self.comfortable_q, self.upper)):
            raise ValueError(f"profile {self.name}: comfortable_q must lie within the position limits")
