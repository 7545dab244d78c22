"""`commands.json` (lvp.robot_commands/v1): joint trajectory and end-effector commands for one robot, computed from
a hand trajectory, with the IK and limits reports. `ExecutionRequest` is what the executor takes."""

from typing import Annotated, Literal

from pydantic import Field, model_validator

from shared.schemas.common import Calibration, Contract, Finite, Fraction, NonNegative, Quat, TableHeight, Vec3
from shared.schemas.trajectory import HandTrajectory

ArmRobot = Literal["franka_panda", "g1_inspire"]
"""The robots the executor drives: `shared.schemas.common.Robot` less "none"."""


class ExecutionOptions(Contract):
    """How to execute a trajectory: `POST /v1/plans/{id}/executions` (the plan's trajectory is used).
    `calibration` null: the robot profile's default; `initial_q` null: the trajectory starts from its first IK
    solution instead of the robot's current configuration."""

    robot: ArmRobot
    calibration: Calibration | None = None
    initial_q: list[Finite] | None = Field(
        None, description="The robot's current joint positions (rad), in the robot's joint_names order."
    )
    min_reached_fraction: Fraction = Field(0.9, description="Below this fraction of reached waypoints the plan fails.")
    table_height: TableHeight | None = Field(
        None, description="Height (m) of the table plane in the robot frame R (z up); null: the robot profile's."
    )


class ExecutionRequest(ExecutionOptions):
    """`POST /v1/executions`: execute a hand trajectory on a robot."""

    trajectory: HandTrajectory


class TrajectoryPoint(Contract):
    """One point of the joint trajectory (ROS trajectory_msgs/JointTrajectoryPoint naming), joint_names order."""

    time_from_start: Finite = Field(ge=0, description="Seconds from the first point.")
    positions: list[Finite] = Field(description="rad")
    velocities: list[Finite] = Field(description="rad/s")
    accelerations: list[Finite] = Field(description="rad/s^2")
    video_time: Finite | None = Field(
        description="Time in the video (s) that this point follows; null during the lead-in from initial_q."
    )

    @model_validator(mode="after")
    def _same_length(self) -> "TrajectoryPoint":
        n = len(self.positions)
        if len(self.velocities) != n or len(self.accelerations) != n:
            raise ValueError(
                f"positions, velocities and accelerations must have one value per joint, got "
                f"{n}, {len(self.velocities)} and {len(self.accelerations)}"
            )
        return self


CommandSource = Literal["retargeting", "fallback_open"]
"""Where end-effector commands came from: the trajectory's retargeting, or (without one) the documented fallback of
holding the gripper or hand open."""


class GripperCommands(Contract):
    """Parallel gripper width per trajectory point, meters."""

    kind: Literal["parallel_gripper"] = "parallel_gripper"
    source: CommandSource
    width: list[NonNegative] = Field(description="Per point, meters, 0 (closed) .. max_width.")
    max_width: Finite = Field(gt=0, description="Fully open width, meters.")


class DexterousCommands(Contract):
    """Inspire hand motor commands per trajectory point, in motor order."""

    kind: Literal["inspire_hand"] = "inspire_hand"
    source: CommandSource
    motor_names: list[str] = Field(description="pinky, ring, middle, index, thumb_bend, thumb_rotation.")
    commands: list[list[Fraction]] = Field(description="Per point, normalised: 1 open, 0 closed.")
    raw: list[list[Annotated[int, Field(ge=0, le=1000)]]] = Field(description="Per point, firmware units 0..1000.")


EndEffectorCommands = Annotated[GripperCommands | DexterousCommands, Field(discriminator="kind")]


class WaypointReport(Contract):
    """IK result for one trajectory frame. Residuals are between the solved and the target end-effector pose."""

    frame: int = Field(ge=0, description="Index of the trajectory frame.")
    video_time: Finite = Field(description="Seconds.")
    position_error: Finite = Field(ge=0, description="Meters.")
    rotation_error: Finite = Field(ge=0, description="Radians (angle of the residual rotation).")
    reached: bool = Field(description="Both residuals within the tolerances; else the best reachable pose is used.")
    iterations: int = Field(ge=0)
    solve_time_ms: Finite = Field(ge=0)


class IKReport(Contract):
    solver: str
    position_tolerance: Finite = Field(gt=0, description="Meters.")
    rotation_tolerance: Finite = Field(gt=0, description="Radians.")
    waypoints: list[WaypointReport]
    reached_fraction: Fraction
    min_reached_fraction: Fraction
    total_solve_time_ms: Finite = Field(ge=0)
    median_solve_time_ms: Finite = Field(ge=0)
    max_solve_time_ms: Finite = Field(ge=0)


class JointLimitReport(Contract):
    joint: str
    lower: Finite = Field(description="Position limit, rad.")
    upper: Finite = Field(description="Position limit, rad.")
    max_velocity: Finite = Field(gt=0, description="rad/s")
    max_acceleration: Finite = Field(gt=0, description="rad/s^2")
    peak_velocity_fraction: Finite = Field(ge=0, description="Peak |velocity| / max_velocity over all points.")
    peak_acceleration_fraction: Finite = Field(ge=0, description="Peak |acceleration| / max_acceleration.")


class LimitsReport(Contract):
    joints: list[JointLimitReport]
    peak_velocity_fraction: Finite = Field(ge=0, description="Largest fraction over all joints.")
    peak_acceleration_fraction: Finite = Field(ge=0, description="Largest fraction over all joints.")
    duration: Finite = Field(ge=0, description="Seconds, lead-in included.")
    lead_in_duration: Finite = Field(ge=0, description="Seconds spent moving from initial_q to the first waypoint.")
    video_duration: Finite = Field(ge=0, description="Seconds of video the trajectory covers.")
    slowdown: Finite = Field(description="(duration - lead_in_duration) / video_duration; 1 = the video's pace.")


class Pose(Contract):
    """A rigid transform: position (m) and rotation (wxyz) of a child frame in its parent frame."""

    position: Vec3
    quaternion_wxyz: Quat


class GripperMapping(Contract):
    """How a width command drives the parallel gripper's finger joints."""

    kind: Literal["parallel_gripper"] = "parallel_gripper"
    finger_joints: list[str] = Field(description="Prismatic joints, each set to width / 2 (m).")
    max_width: Finite = Field(gt=0, description="Fully open width, meters.")


class MotorMapping(Contract):
    """One Inspire motor: command c in [0, 1] puts `joint` at upper - c (upper - lower) (rad)."""

    motor: str
    joint: str
    lower: Finite = Field(description="Joint angle at command 0 (closed), rad.")
    upper: Finite = Field(description="Joint angle at command 1 (open), rad.")


class InspireMapping(Contract):
    """How the Inspire hand's motor commands drive its joints; distal joints follow their proximal joint (mimic)."""

    kind: Literal["inspire_hand"] = "inspire_hand"
    motors: list[MotorMapping]
    command_scale: int = Field(description="Firmware units per normalised unit: raw = round(scale x command).")


EndEffectorMapping = Annotated[GripperMapping | InspireMapping, Field(discriminator="kind")]


class RobotDescription(Contract):
    """The robot the commands are for: where its model comes from and which frames they refer to."""

    urdf_name: str = Field(description="The URDF's <robot name>.")
    urdf: str = Field(description="Path of the URDF inside its package.")
    package: str = Field(description="The package that ships the URDF, with its version.")
    attachments: list[str] = Field(description="What the executor adds to the URDF, e.g. a hand on a flange.")
    base_frame: str = Field(description="Frame R: calibration, poses and the table height are expressed in it.")
    end_effector_frame: str = Field(description="The frame that follows the human wrist (the TCP).")
    flange_frame: str = Field(description="Frame of the last commanded joint, after its rotation.")
    tcp_offset: Pose = Field(description="end_effector_frame in flange_frame.")
    wrist_to_end_effector: Pose = Field(description="end_effector_frame in the human palm frame.")
    end_effector: EndEffectorMapping


class CollisionPair(Contract):
    """Two bodies whose distance is checked; `table` is the table plane."""

    a: str
    b: str


class PointCollisions(Contract):
    """Collision check of one trajectory point (same index as `points`)."""

    min_distance: Finite = Field(description="Smallest distance over every checked pair, meters; < 0: penetration.")
    closest: CollisionPair
    collisions: list[CollisionPair] = Field(description="Pairs closer than the report's margin.")


class CollisionReport(Contract):
    """Self-collision of arm and hand and collision with the table plane, at every point, on the collision models
    of the URDF (Pinocchio + coal). Adjacent links, pairs the SRDF disables and bodies resting on the table (the
    robot's base) are not checked."""

    table_height: Finite = Field(description="z of the table plane in R, meters.")
    table_height_source: Literal["request", "profile"]
    margin: Finite = Field(ge=0, description="Pairs closer than this (m) count as colliding.")
    pairs_checked: int = Field(ge=0)
    points: list[PointCollisions]
    colliding_points: int = Field(ge=0)
    min_distance: Finite = Field(description="Smallest distance over all points, meters.")
    closest: CollisionPair


class RobotCommands(Contract):
    schema_: Literal["lvp.robot_commands/v1"] = Field("lvp.robot_commands/v1", alias="schema")
    robot: ArmRobot
    description: RobotDescription
    status: Literal["succeeded", "failed"]
    reason: str | None = Field(None, description="Why the plan failed; null when it succeeded.")
    control_hz: Finite = Field(gt=0)
    joint_names: list[str]
    points: list[TrajectoryPoint] = Field(min_length=1)
    end_effector: EndEffectorCommands
    ik: IKReport
    limits: LimitsReport
    calibration: Calibration = Field(
        description="The camera-to-robot transform used: p_R = rotation p_C0 + translation."
    )
    calibration_source: Literal["request", "profile"]
    collisions: CollisionReport

    model_config = {"populate_by_name": True}

    @model_validator(mode="after")
    def _consistent(self) -> "RobotCommands":
        n = len(self.joint_names)
        for i, p in enumerate(self.points):
            if len(p.positions) != n:
                raise ValueError(f"point {i} has {len(p.positions)} positions for {n} joints")
        times = [p.time_from_start for p in self.points]
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ValueError("time_from_start must be strictly increasing")
        ee = self.end_effector
        count = len(ee.width) if isinstance(ee, GripperCommands) else len(ee.commands)
        if count != len(self.points):
            raise ValueError(f"end-effector commands have {count} entries for {len(self.points)} points")
        if len(self.collisions.points) != len(self.points):
            raise ValueError(f"collisions has {len(self.collisions.points)} entries for {len(self.points)} points")
        return self
