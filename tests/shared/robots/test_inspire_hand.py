"""The project's Inspire hand description: loads in Pinocchio, matches the reference kinematics, maps commands."""

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from shared.robots import inspire_hand as ih

REFERENCE = Path(__file__).resolve().parents[4] / "shared" / "reference" / "inspire_hand" / "inspire_hand_right.urdf"


def test_urdf_loads_with_six_actuated_and_six_mimic_joints() -> None:
    plain = pin.buildModelFromXML(ih.urdf())
    assert plain.nq == 12
    mimic = pin.buildModelFromXML(ih.urdf(), mimic=True)
    assert mimic.nv == 6
    assert {j.name for j in ih.actuated_joints()} == set(ih.MOTOR_JOINTS)
    for name in (*ih.TIP_LINKS, ih.HAND_LINK):
        assert plain.existFrame(name)


def test_only_the_right_hand_is_described() -> None:
    with pytest.raises(ValueError, match="right"):
        ih.urdf("left")


def _joints(root: ET.Element) -> dict[str, dict]:
    out = {}
    for j in root.iter("joint"):
        origin, axis, limit, mimic = (j.find(t) for t in ("origin", "axis", "limit", "mimic"))
        out[j.get("name")] = {
            "type": j.get("type"),
            "parent": j.find("parent").get("link"),
            "child": j.find("child").get("link"),
            "xyz": [float(v) for v in origin.get("xyz").split()],
            "rpy": [float(v) for v in origin.get("rpy").split()],
            "axis": None if axis is None else [float(v) for v in axis.get("xyz").split()],
            "limit": None if limit is None else (float(limit.get("lower")), float(limit.get("upper"))),
            "mimic": None
            if mimic is None
            else (mimic.get("joint"), float(mimic.get("multiplier")), float(mimic.get("offset"))),
        }
    return out


@pytest.mark.skipif(not REFERENCE.is_file(), reason="the reference URDF (shared/reference) is not beside the repo")
def test_kinematics_equal_the_reference_description() -> None:
    ours, theirs = _joints(ET.fromstring(ih.urdf())), _joints(ET.parse(REFERENCE).getroot())
    assert ours.keys() == theirs.keys()
    for name in ours:
        assert ours[name] == theirs[name], name
    a, b = pin.buildModelFromXML(ih.urdf()), pin.buildModelFromUrdf(str(REFERENCE))
    da, db = a.createData(), b.createData()
    rng = np.random.default_rng(0)
    for _ in range(5):
        qa = rng.uniform(a.lowerPositionLimit, a.upperPositionLimit)
        qb = np.zeros(b.nq)
        for j in range(1, b.njoints):
            qb[b.joints[j].idx_q] = qa[a.joints[a.getJointId(b.names[j])].idx_q]
        pin.framesForwardKinematics(a, da, qa)
        pin.framesForwardKinematics(b, db, qb)
        for tip in ih.TIP_LINKS:
            assert np.allclose(da.oMf[a.getFrameId(tip)].homogeneous, db.oMf[b.getFrameId(tip)].homogeneous)


def test_palm_faces_minus_x_and_fingers_point_minus_y_in_hand_base_link() -> None:
    model = pin.buildModelFromXML(ih.urdf())
    data = model.createData()
    hand = model.getFrameId(ih.HAND_LINK)

    def tips(q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(model, data, q)
        return np.array([data.oMf[hand].actInv(data.oMf[model.getFrameId(t)].translation) for t in ih.TIP_LINKS])

    open_tips, closed_tips = tips(model.lowerPositionLimit), tips(model.upperPositionLimit)
    assert np.all(open_tips[1:, 1] < -0.15)  # extended fingers reach past the knuckles along -y
    assert np.all(closed_tips[1:, 0] < open_tips[1:, 0] - 0.02)  # flexing moves the tips toward -x (the palm)


@pytest.mark.parametrize("motor", range(6))
def test_command_mapping_is_one_open_zero_closed_and_inverts(motor: int) -> None:
    lower, upper = ih.MOTOR_RANGES[motor]
    assert ih.motor_command(lower, motor) == 1.0
    assert ih.motor_command(upper, motor) == 0.0
    assert ih.motor_command(upper + 1.0, motor) == 0.0 and ih.motor_command(lower - 1.0, motor) == 1.0
    for c in (0.0, 0.25, 0.5, 1.0):
        assert ih.motor_command(ih.joint_angle(c, motor), motor) == pytest.approx(c)
    assert ih.raw_command(0.4567) == 457 and ih.raw_command(1.2) == 1000 and ih.raw_command(-0.1) == 0


def test_motor_commands_follow_motor_order() -> None:
    angles = {name: ih.MOTOR_RANGES[i][1] for i, name in enumerate(ih.MOTOR_JOINTS)}
    angles["index_proximal_joint"] = 0.0
    assert ih.motor_commands(angles) == [0.0, 0.0, 0.0, 1.0, 0.0, 0.0]
    assert ih.MOTOR_NAMES[3] == "index"


def test_write_urdf(tmp_path: Path) -> None:
    path = ih.write_urdf(tmp_path / "hand" / "inspire_hand_right.urdf")
    assert pin.buildModelFromUrdf(str(path)).nq == 12
