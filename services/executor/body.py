"""The robot's body: the commanded arm with its end effector's joints free, and the URDF's collision and visual
geometry on it. The collision checks and the replay render pose it from a commands document.

The IK model (`services.executor.model`) locks the gripper fingers and hand joints; here they follow the
end-effector commands, so that a closing gripper or hand is checked and drawn as it is commanded.
"""

from dataclasses import dataclass
from functools import cache

import numpy as np
import pinocchio as pin

from services.executor.profile import InspireHand, ParallelGripper, RobotProfile
from services.executor.robots import get_profile
from services.executor.robots.data import robots_dir
from shared.robots import inspire_hand


@dataclass(frozen=True)
class RobotBody:
    """Joints: the profile's arm joints, then the end effector's (finger joints, or every Inspire hand joint).
    The model's world is the robot base frame R."""

    profile: RobotProfile
    model: pin.Model
    collision: pin.GeometryModel
    visual: pin.GeometryModel
    arm_q: np.ndarray  # index in q of each arm joint, in profile.joint_names order
    ee_q: dict[str, int]  # index in q of each end-effector joint, by name

    @property
    def ee_joints(self) -> frozenset[int]:
        """Joint ids (not q indices) of the end effector's joints."""
        return frozenset(self.model.getJointId(name) for name in self.ee_q)

    def open_command(self) -> np.ndarray:
        """The end-effector command of a fully open gripper or hand."""
        ee = self.profile.end_effector
        if isinstance(ee, ParallelGripper):
            return np.array([ee.max_width])
        return np.ones(len(inspire_hand.MOTOR_NAMES))

    def configuration(self, arm: np.ndarray, end_effector: np.ndarray) -> np.ndarray:
        """q for arm joint positions (rad) and one end-effector command: a gripper width (m, shape (1,)) or the
        Inspire hand's 6 normalised motor commands (1 open) in motor order."""
        q = pin.neutral(self.model)
        q[self.arm_q] = arm
        ee = self.profile.end_effector
        if isinstance(ee, ParallelGripper):
            for name in ee.finger_joints:
                q[self.ee_q[name]] = float(end_effector[0]) / 2
            return q
        angles = {
            name: inspire_hand.joint_angle(float(c), i)
            for i, (name, c) in enumerate(zip(inspire_hand.MOTOR_JOINTS, end_effector))
        }
        for joint in inspire_hand.joints("right"):
            if joint.mimic is not None:
                angles[joint.name] = joint.mimic.multiplier * angles[joint.mimic.joint] + joint.mimic.offset
        for name, angle in angles.items():
            q[self.ee_q[name]] = angle
        return q


def _end_effector_joints(profile: RobotProfile) -> tuple[str, ...]:
    ee = profile.end_effector
    if isinstance(ee, ParallelGripper):
        return ee.finger_joints
    assert isinstance(ee, InspireHand)
    return tuple(j.name for j in inspire_hand.joints("right") if not j.fixed)


def _build(profile: RobotProfile) -> RobotBody:
    full, collision, visual = profile.build_body(str(robots_dir().parent.parent))
    keep = set(profile.joint_names) | set(_end_effector_joints(profile))
    reference = pin.neutral(full)
    for name, value in profile.locked_positions.items():
        reference[full.joints[full.getJointId(name)].idx_q] = value
    locked = [j for j in range(1, full.njoints) if full.names[j] not in keep]
    model, (collision, visual) = pin.buildReducedModel(full, [collision, visual], locked, reference)
    index = {model.names[j]: model.joints[j].idx_q for j in range(1, model.njoints)}
    return RobotBody(
        profile=profile,
        model=model,
        collision=collision,
        visual=visual,
        arm_q=np.array([index[n] for n in profile.joint_names]),
        ee_q={n: index[n] for n in _end_effector_joints(profile)},
    )


@cache
def load_body(name: str) -> RobotBody:
    """The body of the robot registered as `name`, built on first use and kept for the process."""
    return _build(get_profile(name))
