"""The robot profiles against their model files and the project's frame conventions."""

import numpy as np
import pinocchio as pin
import pytest

from services.executor.ik import DampedLeastSquaresIK
from services.executor.model import load_robot
from services.executor.robots import PROFILES, get_profile
from services.executor.robots.g1_inspire import WRIST_LINK
from shared.errors import InvalidInput
from shared.geometry import INDEX_MCP, PINKY_MCP, WRIST, palm_frame
from shared.robots import inspire_hand


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_limits_agree_with_the_urdf(name: str) -> None:
    profile = PROFILES[name]
    full = profile.build_model()
    for i, joint in enumerate(profile.joint_names):
        idx = full.joints[full.getJointId(joint)].idx_q
        assert profile.lower[i] == pytest.approx(full.lowerPositionLimit[idx])
        assert profile.upper[i] == pytest.approx(full.upperPositionLimit[idx])
        assert profile.max_velocity[i] == pytest.approx(full.velocityLimit[idx])
    robot = load_robot(name)
    assert robot.nq == len(profile.joint_names) == 7


def test_unknown_robot_is_invalid_input() -> None:
    with pytest.raises(InvalidInput, match="franka_panda, g1_inspire"):
        get_profile("ur5")


def test_g1_hand_palm_frame_is_the_human_palm_convention() -> None:
    """At any arm configuration, the palm frame computed (shared.geometry.palm_frame) from the robot hand's own
    wrist and knuckle positions is the pose that the profile's wrist_to_ee maps onto the end effector."""
    robot = load_robot("g1_inspire")
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(robot.lower, robot.upper)
        pin.framesForwardKinematics(model, data, q)
        points = np.zeros((21, 3))
        points[WRIST] = data.oMf[model.getFrameId(inspire_hand.HAND_LINK)].translation
        points[INDEX_MCP] = data.oMf[model.getFrameId("index_proximal")].translation
        points[PINKY_MCP] = data.oMf[model.getFrameId("pinky_proximal")].translation
        palm = pin.SE3(palm_frame(points), points[WRIST])
        ee = data.oMf[robot.ee_frame_id]
        assert np.allclose((palm * robot.profile.wrist_to_ee).homogeneous, ee.homogeneous, atol=1e-9)


def test_g1_hand_is_mounted_thumb_up_fingers_forward() -> None:
    robot = load_robot("g1_inspire")
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, np.zeros(7))
    wrist = data.oMf[model.getFrameId(WRIST_LINK)]
    tip = wrist.actInv(data.oMf[model.getFrameId("middle_tip")].translation)
    thumb = wrist.actInv(data.oMf[model.getFrameId("thumb_proximal_base")].translation)
    assert tip[0] > 0.2 and abs(tip[1]) < 0.03  # fingers along the forearm (+x of the wrist link)
    index, pinky = (
        wrist.actInv(data.oMf[model.getFrameId(f)].translation) for f in ("index_proximal", "pinky_proximal")
    )
    assert index[2] > pinky[2]  # index above pinky: thumb side up
    assert thumb[1] > 0  # the thumb sits on the palm side, toward the body's midline


def test_panda_tcp_approaches_along_the_fingers() -> None:
    robot = load_robot("franka_panda")
    offset = robot.profile.wrist_to_ee
    assert np.allclose(offset.rotation[:, 2], [0.0, 1.0, 0.0])  # TCP z = palm y (wrist -> fingers)
    assert offset.translation[1] > 0.05
    assert np.isclose(np.linalg.det(offset.rotation), 1.0)


def _palm(fingers: list[float], normal: list[float]) -> np.ndarray:
    """Palm frame axes (columns x, y, z) in C0 for a finger direction (y) and palm normal (z)."""
    y, z = np.array(fingers, dtype=float), np.array(normal, dtype=float)
    return np.stack([np.cross(y, z), y, z], axis=1)


@pytest.mark.parametrize("name", sorted(PROFILES))
@pytest.mark.parametrize(
    "fingers, normal",
    [([0, 0, 1], [0, 1, 0]), ([0, 0, 1], [-1, 0, 0]), ([0, 0.5, 0.866], [0, 0.866, -0.5]), ([0, -1, 0], [0, 0, 1])],
)
def test_default_anchor_is_reachable_for_a_forward_reaching_hand(name: str, fingers: list, normal: list) -> None:
    """The default calibration's centre, where the median wrist goes, is a place where the arm can take a wrist
    that reaches forward (away from the camera: fingers ahead, palm down or to the side) or, as the stub planner
    draws it, shows its back to the camera with the fingers up."""
    robot = load_robot(name)
    anchor = robot.profile.default_calibration
    wrist = pin.SE3(np.array(anchor.rotation) @ _palm(fingers, normal), np.array(anchor.centre))
    solver = DampedLeastSquaresIK(robot)
    sol = solver.solve_with_restarts(
        wrist * robot.profile.wrist_to_ee, [robot.comfortable_q, robot.mid_range], np.random.default_rng(0), restarts=30
    )
    assert sol.reached
