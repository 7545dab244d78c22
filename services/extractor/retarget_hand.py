"""Retargeting the human hand to the Inspire right hand: vector optimisation on the hand's Pinocchio model.

Each finger is compared as a direction in its own palm frame (shared.geometry.palm_frame, applied to the human's
keypoints and to the robot's wrist and knuckles alike): the human's from the finger's base keypoint to its tip, the
robot's from the finger's base joint to its tip frame. A DexPilot-style pinch term pulls the robot's thumb and
index tips together as the human's come together, and a small term keeps each frame near the one before.

The unknowns are the 6 motor joints (MOTOR_JOINTS order); the 6 other joints follow their mimic law
q = multiplier * q_driver + offset. Each frame is solved by damped Gauss-Newton from the previous frame's solution,
with every step projected into the motor joints' bounds, which are narrowed so that every mimic joint stays inside
its own limits too.
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from shared.geometry import (
    INDEX_MCP,
    INDEX_TIP,
    PINKY_MCP,
    THUMB_TIP,
    WRIST,
    palm_frame,
)
from shared.robots import inspire_hand

FINGERS: tuple[tuple[str, int, int, str, str], ...] = (
    ("thumb", 1, 4, "thumb_proximal", "thumb_tip"),
    ("index", 5, 8, "index_proximal", "index_tip"),
    ("middle", 9, 12, "middle_proximal", "middle_tip"),
    ("ring", 13, 16, "ring_proximal", "ring_tip"),
    ("pinky", 17, 20, "pinky_proximal", "pinky_tip"),
)
"""Per finger: name, human base and tip keypoints (MediaPipe order), robot base and tip frames."""


@dataclass(frozen=True)
class RetargetConfig:
    """Weights of the vector optimisation (unitless: residuals are unit-vector differences and meters)."""

    finger_weight: float = 1.0
    thumb_weight: float = 1.0
    pinch_weight: float = 400.0
    """Weight of the thumb-index vector (m^-2): at 1 cm of pinch mismatch it costs what 0.2 rad of direction does."""
    pinch_near: float = 0.03
    pinch_far: float = 0.06
    """Human thumb-index tip distance (m) at which the pinch term is fully on / off, ramping linearly between."""
    smooth_weight: float = 0.01
    """Weight (rad^-2) of the step from the previous frame's solution."""
    iterations: int = 5
    first_iterations: int = 30
    tolerance: float = 1e-3
    """Stop when a step is below this (rad)."""
    damping: float = 1e-4


@dataclass(frozen=True)
class DexterousResult:
    joint_names: list[str]
    joint_angles: np.ndarray
    """(T, 12) radians, in joint_names order."""
    motor_names: list[str]
    motor_commands: np.ndarray
    """(T, 6) normalised commands in [0, 1], 1 open, motor order."""
    human_directions: np.ndarray
    """(T, 5, 3) unit finger directions in the human palm frame (thumb, index, middle, ring, pinky)."""
    robot_directions: np.ndarray
    """(T, 5, 3) the robot's, in its palm frame."""

    def direction_errors_deg(self) -> np.ndarray:
        """(T, 5) angle between the robot's and the human's finger directions, degrees."""
        cos = np.clip(np.einsum("tfi,tfi->tf", self.human_directions, self.robot_directions), -1.0, 1.0)
        return np.degrees(np.arccos(cos))


class InspireRetargeter:
    """Built once per worker: the Pinocchio model of the project's Inspire right hand and its mimic coupling."""

    def __init__(self, config: RetargetConfig = RetargetConfig()) -> None:
        self.config = config
        self.model = pin.buildModelFromXML(inspire_hand.urdf("right"))
        self.data = self.model.createData()
        movable = [j for j in inspire_hand.joints("right") if not j.fixed]
        self.joint_names = [j.name for j in movable]
        self._q_index = np.array([self.model.joints[self.model.getJointId(n)].idx_q for n in self.joint_names])
        motors = list(inspire_hand.MOTOR_JOINTS)
        # q (model order) = coupling @ x + offset for motor angles x (motor order).
        self._coupling = np.zeros((self.model.nq, len(motors)))
        self._offset = np.zeros(self.model.nq)
        lower = np.array([next(j.lower for j in movable if j.name == m) for m in motors])
        upper = np.array([next(j.upper for j in movable if j.name == m) for m in motors])
        for j, qi in zip(movable, self._q_index):
            driver, multiplier, offset = (
                (j.mimic.joint, j.mimic.multiplier, j.mimic.offset) if j.mimic else (j.name, 1.0, 0.0)
            )
            m = motors.index(driver)
            self._coupling[qi, m] = multiplier
            self._offset[qi] = offset
            # Keep the mimic joint inside its own limits over the driver's range.
            lower[m] = max(lower[m], (j.lower - offset) / multiplier)
            upper[m] = min(upper[m], (j.upper - offset) / multiplier)
        self.lower, self.upper = lower, upper
        self._palm = self._robot_palm()
        self._moving_ids = [self.model.getFrameId(f[4]) for f in FINGERS] + [self.model.getFrameId(FINGERS[0][3])]
        self._fixed_bases = np.array([self._frame_origin(f[3]) for f in FINGERS]) @ self._palm
        self._palm_length = float(np.linalg.norm(self._frame_origin("middle_proximal")))

    def _frame_origin(self, frame: str) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, self._offset)
        return self.data.oMf[self.model.getFrameId(frame)].translation.copy()

    def _robot_palm(self) -> np.ndarray:
        """The robot's palm frame in its root frame, from the wrist (root origin) and the index and pinky knuckles."""
        points = np.zeros((21, 3))
        points[WRIST] = self._frame_origin(inspire_hand.ROOT_LINK)
        points[INDEX_MCP] = self._frame_origin("index_proximal")
        points[PINKY_MCP] = self._frame_origin("pinky_proximal")
        return palm_frame(points)

    def joint_positions(self, motors: np.ndarray) -> np.ndarray:
        """Model-order joint angles (rad) for motor angles (6,) (rad)."""
        return self._coupling @ motors + self._offset

    def directions_at(self, joint_angles: np.ndarray) -> np.ndarray:
        """Robot finger directions (5, 3) in its palm frame at joint angles (12,) in joint_names order (rad)."""
        q = np.zeros(self.model.nq)
        q[self._q_index] = joint_angles
        pin.framesForwardKinematics(self.model, self.data, q)
        tips = np.array([self.data.oMf[i].translation for i in self._moving_ids]) @ self._palm
        bases = self._fixed_bases.copy()
        bases[0] = tips[5]
        v = tips[:5] - bases
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    def retarget(self, keypoints: np.ndarray, palm_rotations: np.ndarray) -> DexterousResult:
        """Robot joints for human keypoints (T, 21, 3) and their palm rotations (T, 3, 3), both in one frame."""
        human = np.einsum("tji,tfj->tfi", palm_rotations, _finger_vectors(keypoints))
        human /= np.linalg.norm(human, axis=2, keepdims=True)
        pinch = np.einsum("tji,tj->ti", palm_rotations, keypoints[:, INDEX_TIP] - keypoints[:, THUMB_TIP])
        human_palm = np.median(np.linalg.norm(keypoints[:, 9] - keypoints[:, WRIST], axis=1))
        pinch_scale = self._palm_length / human_palm
        motors = np.zeros((len(keypoints), len(self.lower)))
        robot = np.zeros_like(human)
        x = np.clip(np.zeros(len(self.lower)), self.lower, self.upper)
        for t in range(len(keypoints)):
            iterations = self.config.first_iterations if t == 0 else self.config.iterations
            x, robot[t] = self._solve(x, human[t], pinch[t], pinch_scale, iterations)
            motors[t] = x
        joints = np.stack([self.joint_positions(m)[self._q_index] for m in motors])
        commands = np.array([[inspire_hand.motor_command(a, i) for i, a in enumerate(m)] for m in motors])
        return DexterousResult(self.joint_names, joints, list(inspire_hand.MOTOR_NAMES), commands, human, robot)

    def _solve(
        self, x: np.ndarray, target: np.ndarray, human_pinch: np.ndarray, pinch_scale: float, iterations: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Damped Gauss-Newton from motor angles x toward finger directions `target` (5, 3) and the human's
        thumb-to-index tip vector `human_pinch` (3,, meters) scaled to the robot's size, both in the palm frame.
        Returns x and the robot's finger directions there."""
        c = self.config
        finger_w = np.sqrt(np.array([c.thumb_weight] + [c.finger_weight] * 4))[:, None, None]
        ramp = (c.pinch_far - np.linalg.norm(human_pinch)) / (c.pinch_far - c.pinch_near)
        pinch_w = np.sqrt(c.pinch_weight * np.clip(ramp, 0.0, 1.0))
        smooth_w = np.sqrt(c.smooth_weight)
        start = x.copy()
        eye = np.eye(len(x))
        for _ in range(iterations):
            directions, jac_dir, pinch, jac_pinch = self._evaluate(x)
            r = np.concatenate(
                [
                    (finger_w[:, :, 0] * (directions - target)).ravel(),
                    pinch_w * (pinch - pinch_scale * human_pinch),
                    smooth_w * (x - start),
                ]
            )
            j = np.concatenate([(finger_w * jac_dir).reshape(-1, len(x)), pinch_w * jac_pinch, smooth_w * eye])
            step = -np.linalg.solve(j.T @ j + c.damping * eye, j.T @ r)
            x_new = np.clip(x + step, self.lower, self.upper)
            moved = np.abs(x_new - x).max()
            x = x_new
            if moved < c.tolerance:
                break
        return x, self._evaluate(x)[0]

    def _evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Robot finger directions (5, 3) in the palm frame with their Jacobians (5, 3, 6), and the thumb-to-index
        tip vector (3,) with its Jacobian (3, 6), at motor angles x."""
        q = self.joint_positions(x)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        ids = self._moving_ids
        position = np.array([self.data.oMf[i].translation for i in ids]) @ self._palm
        jac = np.einsum(
            "ji,fjk,kl->fil",
            self._palm,
            np.array([pin.getFrameJacobian(self.model, self.data, i, frame)[:3] for i in ids]),
            self._coupling,
        )
        # Rows 0-4 are the tips; row 5 is the thumb's base, the only finger base that moves (with thumb yaw).
        bases, jac_bases = self._fixed_bases.copy(), np.zeros((len(FINGERS), 3, len(x)))
        bases[0], jac_bases[0] = position[5], jac[5]
        v = position[:5] - bases
        n = np.linalg.norm(v, axis=1)
        u = v / n[:, None]
        projector = (np.eye(3)[None] - u[:, :, None] * u[:, None, :]) / n[:, None, None]
        jac_dir = np.einsum("fij,fjk->fik", projector, jac[:5] - jac_bases)
        return u, jac_dir, position[1] - position[0], jac[1] - jac[0]


def _finger_vectors(keypoints: np.ndarray) -> np.ndarray:
    """(T, 5, 3) base-to-tip vectors of the five fingers, in the keypoints' frame."""
    bases = [f[1] for f in FINGERS]
    tips = [f[2] for f in FINGERS]
    return keypoints[:, tips] - keypoints[:, bases]
