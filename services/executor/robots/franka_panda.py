"""Franka Emika Panda with its parallel gripper, from example-robot-data's `panda.urdf`.

Limits are Franka's published joint limits (REFERENCE.md, "Robots"); the finger joints are locked in the model
because the gripper is commanded by width, not by the arm's trajectory.
"""

import numpy as np
import pinocchio as pin

from services.executor.profile import AnchoredCalibration, Description, ParallelGripper, RobotProfile, Table
from services.executor.robots.data import robot_file

URDF = "panda_description/urdf/panda.urdf"
SRDF = "panda_description/srdf/panda.srdf"

# Human palm frame -> TCP: the approach axis (TCP z) is the direction from the wrist to the fingers (palm y),
# the jaws close along the palm normal (palm z), TCP x = y cross z = -(palm x). The TCP sits about a palm length
# (9 cm) from the wrist toward the fingers, where a human hand holds what it grasps.
WRIST_TO_TCP = pin.SE3(
    np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]),
    np.array([0.0, 0.09, 0.0]),
)


def build_model() -> pin.Model:
    return pin.buildModelFromUrdf(str(robot_file(URDF)))


def build_body(package_dir: str) -> tuple[pin.Model, pin.GeometryModel, pin.GeometryModel]:
    model, collision, visual = pin.buildModelsFromUrdf(str(robot_file(URDF)), package_dir)
    return model, collision, visual


FRANKA_PANDA = RobotProfile(
    name="franka_panda",
    build_model=build_model,
    build_body=build_body,
    base_frame="panda_link0",
    ee_frame="panda_hand_tcp",
    joint_names=tuple(f"panda_joint{i}" for i in range(1, 8)),
    lower=(-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973),
    upper=(2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973),
    max_velocity=(2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61),
    max_acceleration=(15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),
    # libfranka's examples run at 1 kHz and interpolate; the paper streams waypoints at 15 Hz.
    control_hz=15.0,
    # Without a calibration the path's median wrist position lands 35 cm in front of the base, 45 cm up: inside
    # the workspace for any hand orientation, with room around it for the TCP 9 cm beyond the wrist.
    default_calibration=AnchoredCalibration(centre=(0.35, 0.0, 0.45)),
    wrist_to_ee=WRIST_TO_TCP,
    # Franka's "ready" posture: elbow up, hand pointing down, far from every limit.
    comfortable_q=(0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4),
    end_effector=ParallelGripper(max_width=0.08, finger_joints=("panda_finger_joint1", "panda_finger_joint2")),
    # A parallel gripper is symmetric under the half turn about its approach axis that tells a left palm frame
    # from a right one, so both hands map onto it.
    hand_sides=("right", "left"),
    # The SRDF's disabled pairs (neighbours, and pairs its authors found never or always in contact) are not checked.
    description=Description(urdf_name="panda", urdf=URDF, package="example-robot-data", srdf=SRDF),
    # A Panda stands on the table it works over: the table is its base plane, under the whole workspace (a box
    # reaching 2 m behind the base), with link0 resting on it.
    table=Table(height=0.0, front=-2.0, resting_links=("panda_link0",)),
    locked_positions={"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04},
)
