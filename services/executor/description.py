"""The `description` section of commands.json: which robot model, frames, TCP and end-effector mapping the
commands refer to, so that a reader can replay them without reading this code."""

from importlib import metadata

import pinocchio as pin
from scipy.spatial.transform import Rotation

from services.executor.model import RobotModel
from services.executor.profile import ParallelGripper
from shared.robots import inspire_hand
from shared.schemas.commands import GripperMapping, InspireMapping, MotorMapping, Pose, RobotDescription


def pose(transform: pin.SE3) -> Pose:
    return Pose(
        position=transform.translation.tolist(),
        quaternion_wxyz=Rotation.from_matrix(transform.rotation).as_quat(scalar_first=True).tolist(),
    )


def _flange(robot: RobotModel) -> tuple[str, pin.SE3]:
    """The last commanded joint's link, and the end-effector frame in it."""
    model = robot.model
    joint = model.getJointId(robot.profile.joint_names[-1])
    link = next(
        f.name
        for f in model.frames
        if f.type == pin.FrameType.BODY and f.parentJoint == joint and f.placement.isIdentity(1e-12)
    )
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    return link, data.oMf[model.getFrameId(link)].inverse() * data.oMf[robot.ee_frame_id]


def _end_effector(robot: RobotModel) -> GripperMapping | InspireMapping:
    ee = robot.profile.end_effector
    if isinstance(ee, ParallelGripper):
        return GripperMapping(finger_joints=list(ee.finger_joints), max_width=ee.max_width)
    return InspireMapping(
        motors=[
            MotorMapping(motor=m, joint=j, lower=lo, upper=hi)
            for m, j, (lo, hi) in zip(inspire_hand.MOTOR_NAMES, inspire_hand.MOTOR_JOINTS, inspire_hand.MOTOR_RANGES)
        ],
        command_scale=inspire_hand.COMMAND_SCALE,
    )


def robot_description(robot: RobotModel) -> RobotDescription:
    profile, description = robot.profile, robot.profile.description
    flange, tcp = _flange(robot)
    return RobotDescription(
        urdf_name=description.urdf_name,
        urdf=description.urdf,
        package=f"{description.package}=={metadata.version(description.package)}",
        attachments=list(description.attachments),
        base_frame=profile.base_frame,
        end_effector_frame=profile.ee_frame,
        flange_frame=flange,
        tcp_offset=pose(tcp),
        wrist_to_end_effector=pose(profile.wrist_to_ee),
        end_effector=_end_effector(robot),
    )
