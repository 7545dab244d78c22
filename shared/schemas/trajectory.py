"""`trajectory.json` (lvp.hand_trajectory/v1): the extractor's hand trajectory in the first camera frame C0,
with the hand retargeted to the Inspire dexterous hand and to a parallel gripper."""

import math
from typing import Annotated, Literal

from pydantic import AfterValidator, BeforeValidator, Field, model_validator

from shared.schemas.common import (
    Contract,
    Finite,
    Fraction,
    HandSide,
    Intrinsics,
    Mat4,
    NonNegative,
    Positive,
    Quat,
    Vec3,
    finite,
    not_bool,
)

Keypoints2 = Annotated[
    list[Annotated[list[Finite], Field(min_length=2, max_length=2)]], Field(min_length=21, max_length=21)
]
Keypoints3 = Annotated[list[Vec3], Field(min_length=21, max_length=21)]


class WristPose(Contract):
    """The wrist (palm frame, see shared.geometry.palm_frame) in C0: position in meters, rotation as wxyz."""

    position: Vec3
    quaternion_wxyz: Quat
    matrix: Mat4

    @model_validator(mode="after")
    def _unit_quaternion(self) -> "WristPose":
        norm = math.sqrt(sum(c * c for c in self.quaternion_wxyz))
        if abs(norm - 1.0) > 1e-3:
            raise ValueError(f"quaternion_wxyz must have unit norm, got norm {norm:.6f}")
        return self

    @model_validator(mode="after")
    def _matrix_matches(self) -> "WristPose":
        if [round(v, 9) for v in self.matrix[3]] != [0.0, 0.0, 0.0, 1.0]:
            raise ValueError(f"matrix must be homogeneous (last row 0 0 0 1), got {self.matrix[3]}")
        column = [row[3] for row in self.matrix[:3]]
        if max(abs(a - b) for a, b in zip(column, self.position)) > 1e-4:
            raise ValueError(f"matrix translation {column} does not match position {self.position}")
        rotation = _rotation_of(self.quaternion_wxyz)
        off = max(abs(self.matrix[i][j] - rotation[i][j]) for i in range(3) for j in range(3))
        if off > 1e-3:
            raise ValueError(f"matrix rotation does not match quaternion_wxyz (entries up to {off:.4f} apart)")
        return self


def _rotation_of(q: list[float]) -> list[list[float]]:
    """The rotation matrix of a quaternion (w, x, y, z), normalised."""
    norm = math.sqrt(sum(c * c for c in q))
    w, x, y, z = (c / norm for c in q)
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]


class TrajectoryFrame(Contract):
    index: int = Field(ge=0)
    t: Finite = Field(ge=0, description="Seconds from the first frame.")
    detected: bool = Field(description="The hand was found in this frame.")
    interpolated: bool = Field(description="Pose filled in by temporal completion, not measured.")
    measured: bool = Field(
        False,
        description="The hand model explained this frame's keypoints and the fit used "
        "them (the complement of `interpolated`; when absent, as in documents of earlier "
        "extractors, taken as that complement).",
    )
    confidence: Finite = Field(ge=0, le=1)
    keypoints_uv: Keypoints2 | None = Field(None, description="21 keypoints in pixels of the planner frame.")
    keypoints_cam0: Keypoints3 | None = Field(None, description="21 keypoints in C0, meters.")
    wrist: WristPose

    @model_validator(mode="before")
    @classmethod
    def _measured_from_interpolated(cls, data: object) -> object:
        if isinstance(data, dict) and "measured" not in data and "interpolated" in data:
            return {**data, "measured": not data["interpolated"]}
        return data


MAX_GRIPPER_WIDTH_M = 0.08
"""The retargeted gripper's fully open width (a Franka Hand's stroke); robots map it onto their own."""
GripperWidth = Annotated[float, Field(ge=0, le=MAX_GRIPPER_WIDTH_M), BeforeValidator(not_bool), AfterValidator(finite)]


class GraspEvent(Contract):
    frame: int = Field(ge=0)
    kind: Literal["close", "open"]


class GraspFrame(Contract):
    """Grasp pose at the pinch point in C0: approach axis from the palm normal, closing axis thumb to index."""

    frame: int = Field(ge=0)
    position: Vec3
    quaternion_wxyz: Quat


class DexterousRetarget(Contract):
    hand: Literal["inspire_right", "inspire_left"]
    joint_names: list[str] = Field(description="12 joints, distal joints mimic their proximal ones.")
    joint_angles: list[list[Finite]] = Field(description="Per frame, radians, in joint_names order.")
    motor_names: list[str] = Field(description="pinky, ring, middle, index, thumb_bend, thumb_rotation.")
    motor_commands: list[list[Fraction]] = Field(description="Per frame, 6 values in [0, 1]: 1 open, 0 closed.")
    fingertip_direction_error_deg: Finite | None = None

    @model_validator(mode="after")
    def _row_lengths(self) -> "DexterousRetarget":
        for field, names in (("joint_angles", self.joint_names), ("motor_commands", self.motor_names)):
            for i, row in enumerate(getattr(self, field)):
                if len(row) != len(names):
                    raise ValueError(f"{field}[{i}] has {len(row)} values for {len(names)} names")
        return self


class GripperRetarget(Contract):
    width: list[GripperWidth] = Field(description=f"Per frame, meters, 0..{MAX_GRIPPER_WIDTH_M}.")
    events: list[GraspEvent]
    grasp_frames: list[GraspFrame]


class Retargeting(Contract):
    dexterous: DexterousRetarget
    gripper: GripperRetarget


class CameraMotion(Contract):
    score: Finite = Field(description="Mean Farneback flow magnitude at 256x256, 4 fps, hand masked (pixels).")
    threshold: Finite
    flagged: bool
    rotations_wxyz: list[Quat] = Field(description="Per frame, camera rotation relative to frame 0.")
    translation_directions: list[Vec3] = Field(description="Per frame, unit direction (or zero) relative to frame 0.")
    degenerate_frames: int = Field(
        0,
        ge=0,
        description="Frames whose background gave no usable geometry (a "
        "textureless or still scene, too few features): taken as no camera motion.",
    )


OTHER_HAND_SCORE = 0.3
"""Mean handedness score (Quality.handedness_score) below which a video likely shows the other hand than the one
asked for. The extraction follows the requested hand whatever MediaPipe's label says: 2D keypoints cannot tell a
hand from its mirror image, and MediaPipe mislabels hands it was not trained on at scores of 0.5-0.7. So a left hand
asked for as the right one is extracted as a right hand seen from its other side (it scores about 0.05)."""


class Quality(Contract):
    detection_rate: Finite = Field(ge=0, le=1)
    longest_gap: int = Field(ge=0, description="Longest run of frames without a detection.")
    mean_jerk: Finite = Field(description="Mean norm of the wrist's third derivative, m/s^3.")
    measured_fraction: Finite = Field(
        0.0,
        ge=0,
        le=1,
        description="Share of the frames the hand model explained "
        "(`measured`); the others are filled in by temporal completion.",
    )
    reprojection_px: NonNegative | None = Field(
        None, description="Median RMS reprojection residual of the hand model over the measured frames, pixels."
    )
    hand_length_m: Positive | None = Field(
        None,
        description="Hand length (wrist to middle fingertip) the "
        "video was lifted with, meters: the population prior, or fitted to the "
        "depth map.",
    )
    depth_residual_m: NonNegative | None = Field(
        None,
        description="With a depth map: RMS difference between it "
        "and the fitted hand's surface over the hand's pixels (inliers), meters.",
    )
    depth_unused: str | None = Field(
        None,
        description="With a depth map that was not used (`depth_used` false): why, e.g. one in other units than "
        "millimetres, which puts the hand at a tenth of the depth its size in the image gives.",
    )
    handedness_score: Fraction | None = Field(
        None,
        description="MediaPipe's handedness score for the requested hand, mean over the detected frames. Below "
        f"{OTHER_HAND_SCORE} the video likely shows the other hand, extracted as this one seen from its other side: "
        "ask again with the other `hand`.",
    )


class HandTrajectory(Contract):
    schema_: Literal["lvp.hand_trajectory/v1"] = Field("lvp.hand_trajectory/v1", alias="schema")
    fps: Finite = Field(gt=0)
    frame_count: int = Field(ge=1)
    width: int = Field(gt=0)
    height: int = Field(gt=0)
    intrinsics: Intrinsics
    intrinsics_source: Literal["request", "default"]
    depth_used: bool = Field(
        False,
        description="The first frame's depth map set the hand's depth. False without one, and with one where the "
        "hand model did not explain the first frame's keypoints (the hand not seen there, or seen too poorly), too "
        "few of the hand's pixels had a depth, or the depth map put the hand outside 0.6-1.6 times the depth at "
        "which an adult hand looks as large (other units, another image): `quality.depth_unused` says which.",
    )
    hand: HandSide
    frames: list[TrajectoryFrame]
    retargeting: Retargeting | None = None
    camera_motion: CameraMotion | None = None
    quality: Quality | None = None

    model_config = {"populate_by_name": True}

    @model_validator(mode="after")
    def _frames_consistent(self) -> "HandTrajectory":
        if len(self.frames) != self.frame_count:
            raise ValueError(f"frame_count is {self.frame_count} but {len(self.frames)} frames are given")
        for i, frame in enumerate(self.frames):
            if frame.index != i:
                raise ValueError(f"frames[{i}].index is {frame.index}: frames must be given in order, indexed 0..n-1")
        times = [f.t for f in self.frames]
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ValueError("frame times must be strictly increasing")
        return self

    @model_validator(mode="after")
    def _retargeting_per_frame(self) -> "HandTrajectory":
        if self.retargeting is None:
            return self
        per_frame = {
            "retargeting.dexterous.joint_angles": len(self.retargeting.dexterous.joint_angles),
            "retargeting.dexterous.motor_commands": len(self.retargeting.dexterous.motor_commands),
            "retargeting.gripper.width": len(self.retargeting.gripper.width),
        }
        for field, count in per_frame.items():
            if count != self.frame_count:
                raise ValueError(f"{field} has {count} entries for {self.frame_count} frames")
        gripper = self.retargeting.gripper
        for field, frames in (
            ("retargeting.gripper.events", [e.frame for e in gripper.events]),
            ("retargeting.gripper.grasp_frames", [g.frame for g in gripper.grasp_frames]),
        ):
            beyond = [f for f in frames if f >= self.frame_count]
            if beyond:
                raise ValueError(f"{field} names frame {beyond[0]}, past the last one ({self.frame_count - 1})")
        return self

    @model_validator(mode="after")
    def _camera_motion_per_frame(self) -> "HandTrajectory":
        if self.camera_motion is None:
            return self
        for field in ("rotations_wxyz", "translation_directions"):
            count = len(getattr(self.camera_motion, field))
            if count != self.frame_count:
                raise ValueError(f"camera_motion.{field} has {count} entries for {self.frame_count} frames")
        return self
