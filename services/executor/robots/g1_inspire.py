"""Unitree G1 (29 DoF) right arm with the project's Inspire right hand bolted to the wrist.

The G1 model is example-robot-data's `g1_29dof_rev_1_0.urdf` (fixed pelvis); legs, waist and the left arm are
locked at 0, so the commanded chain is the 7 joints from the right shoulder to `right_wrist_yaw_link`. The hand
from `shared.robots.inspire_hand` is appended at the flange below; its joints are locked open in the arm model
(the hand is commanded by its motors, not by the arm's trajectory).
"""

import coal
import numpy as np
import pinocchio as pin

from services.executor.profile import AnchoredCalibration, Description, InspireHand, RobotProfile, Table
from services.executor.robots.data import robot_file
from shared.geometry import INDEX_MCP, PINKY_MCP, WRIST, palm_frame
from shared.robots import inspire_hand

URDF = "g1_description/urdf/g1_29dof_rev_1_0.urdf"
WRIST_LINK = "right_wrist_yaw_link"
STOCK_HAND_LINK = "right_rubber_hand"

# Flange: the hand's mounting face (`base`) at the point where Unitree's URDF mounts the stock right hand
# (`right_hand_palm_joint`, 41.5 mm along the wrist yaw link's x), turned so that the fingers (base +z) point
# along the forearm (wrist +x) and the palm (base +x) faces the body's midline (wrist +y): thumb up at q = 0.
FLANGE = pin.SE3(
    np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    np.array([0.0415, -0.003, 0.0]),
)

PATH_CENTRE = (0.2, -0.15, 0.3)
"""Without a calibration, the wrist path is translated so that its median position sits here (pelvis frame, m):
20 cm in front of the right shoulder (at (0, -0.1, 0.29)), at its height, 5 cm outboard, the middle of the arm's
0.45 m reach. The reference implementation's point, (0.25, -0.4, 0.1), is 0.435 m from this model's shoulder, at
the edge of the reach, and this profile's former (0.25, -0.25, 0.1) in front of the hip still pinned the wrist yaw
joint on its limit for a palm facing away from the camera: exact stub-plan wrist paths reached 65% of their
waypoints there on average, and all of them here."""


def _hand_wrist_to_ee() -> pin.SE3:
    """Pose of `hand_base_link` in the palm frame that shared.geometry.palm_frame gives the robot hand's own
    wrist and knuckles (index and pinky MCP joints), so a human palm pose maps onto the same robot palm pose."""
    origins = {j.name: np.array(j.xyz) for j in inspire_hand.joints("right") if j.parent == inspire_hand.HAND_LINK}
    points = np.zeros((21, 3))
    points[WRIST] = 0.0
    points[INDEX_MCP] = origins["index_proximal_joint"]
    points[PINKY_MCP] = origins["pinky_proximal_joint"]
    rotation = palm_frame(points)  # palm axes in hand_base_link coordinates
    return pin.SE3(rotation, np.zeros(3)).inverse()


FINGER_RADIUS = 0.008
"""Radius (m) of the capsules drawn for the Inspire fingers, which the hand's description gives no geometry."""


def _finger_capsules(hand: pin.Model, visual: pin.GeometryModel) -> None:
    """A capsule along every finger link of the hand, from its joint to the next joint or fingertip frame."""
    for joint in inspire_hand.joints("right"):
        if joint.parent == inspire_hand.HAND_LINK or joint.parent == inspire_hand.ROOT_LINK:
            continue
        segment = np.array(joint.xyz)  # the child's origin in the parent link's frame
        length = float(np.linalg.norm(segment))
        rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), segment / length).matrix()
        frame = hand.getFrameId(joint.parent)
        obj = pin.GeometryObject(
            f"{joint.parent}_capsule",
            hand.frames[frame].parentJoint,
            frame,
            hand.frames[frame].placement * pin.SE3(rotation, segment / 2),
            coal.Capsule(FINGER_RADIUS, length / 2),
        )
        obj.meshColor = np.array([0.85, 0.85, 0.85, 1.0])
        visual.addGeometryObject(obj)


def build_body(package_dir: str) -> tuple[pin.Model, pin.GeometryModel, pin.GeometryModel]:
    """G1 and the Inspire hand with collision and visual geometry (the hand's palm primitives for both, and
    capsules for its fingers in the visual model)."""
    g1, g1_collision, g1_visual = pin.buildModelsFromUrdf(str(robot_file(URDF)), package_dir)
    for geometry in (g1_collision, g1_visual):  # the Inspire hand replaces the stock right hand
        for obj in list(geometry.geometryObjects):
            if g1.frames[obj.parentFrame].name == STOCK_HAND_LINK:
                geometry.removeGeometryObject(obj.name)
    text = inspire_hand.urdf("right")
    hand = pin.buildModelFromXML(text)
    hand_collision = pin.buildGeomFromUrdfString(hand, text, pin.GeometryType.COLLISION)
    hand_visual = pin.buildGeomFromUrdfString(hand, text, pin.GeometryType.COLLISION)
    _finger_capsules(hand, hand_visual)
    wrist = g1.getFrameId(WRIST_LINK)
    model, collision = pin.appendModel(g1, hand, g1_collision, hand_collision, wrist, FLANGE)
    _, visual = pin.appendModel(g1, hand, g1_visual, hand_visual, wrist, FLANGE)
    return model, collision, visual


def build_model() -> pin.Model:
    """G1 with the Inspire hand appended at the flange (all joints free; the loader locks what is not commanded)."""
    g1 = pin.buildModelFromUrdf(str(robot_file(URDF)))
    hand = pin.buildModelFromXML(inspire_hand.urdf("right"))
    return pin.appendModel(g1, hand, g1.getFrameId(WRIST_LINK), FLANGE)


G1_INSPIRE = RobotProfile(
    name="g1_inspire",
    build_model=build_model,
    build_body=build_body,
    base_frame="pelvis",
    ee_frame=inspire_hand.HAND_LINK,
    joint_names=(
        "right_shoulder_pitch_joint",
        "right_shoulder_roll_joint",
        "right_shoulder_yaw_joint",
        "right_elbow_joint",
        "right_wrist_roll_joint",
        "right_wrist_pitch_joint",
        "right_wrist_yaw_joint",
    ),
    # Position and velocity limits as in the URDF.
    lower=(-3.0892, -2.2515, -2.618, -1.0472, -1.972222054, -1.614429558, -1.614429558),
    upper=(2.6704, 1.5882, 2.618, 2.0944, 1.972222054, 1.614429558, 1.614429558),
    max_velocity=(37.0, 37.0, 37.0, 37.0, 37.0, 22.0, 22.0),
    # The URDF has no acceleration limits and Unitree publishes none for the arm. These are the project's choice,
    # of the order of Franka's (7.5..20 rad/s^2): a humanoid arm moving a hand near people should not be faster.
    max_acceleration=(10.0, 10.0, 10.0, 10.0, 20.0, 20.0, 20.0),
    control_hz=5.0,  # the paper's G1 command rate
    default_calibration=AnchoredCalibration(centre=PATH_CENTRE),
    wrist_to_ee=_hand_wrist_to_ee(),
    # Elbow bent, forearm forward, hand in front of the right hip: mid-workspace and away from every limit.
    comfortable_q=(-0.3, -0.3, 0.0, 0.6, 0.0, 0.0, 0.0),
    end_effector=InspireHand(motor_names=inspire_hand.MOTOR_NAMES, hand="inspire_right"),
    # The palm frame of a left hand is a mirror image; it does not map onto a right hand.
    hand_sides=("right",),
    description=Description(
        urdf_name="g1_29dof_rev_1_0",
        urdf=URDF,
        package="example-robot-data",
        attachments=(
            f"inspire_hand_right (shared.robots.inspire_hand) at {WRIST_LINK}, flange xyz "
            f"{tuple(float(v) for v in FLANGE.translation)} m",
        ),
    ),
    # A table top at 0.7 m for a G1 standing with its pelvis 0.8 m up, its edge 15 cm in front of the pelvis:
    # the arm hanging at the side stays clear of it.
    table=Table(height=-0.1, front=0.15),
)
