"""Artifacts a planner stage writes: `stages/<k>/stage.json`, for the stub backend `stages/<k>/truth.json`, and with
best-of-N `samples` each candidate's `stages/<k>/candidates/<i>/score.json`."""

from typing import Annotated, Any, Literal

from pydantic import Field

from shared.schemas.common import Contract, Finite, Fraction, Intrinsics, Quat, Vec3

Keypoints3 = Annotated[list[Vec3], Field(min_length=21, max_length=21)]


class CandidateScore(Contract):
    """`stages/<k>/candidates/<i>/score.json`: how executable candidate i of stage k is (shared.scoring).

    `score` is the weighted mean of the components that exist (IK and joint-limit margin only with a robot); a
    candidate whose extraction failed scores 0. Each component is in [0, 1], higher is better."""

    schema_: Literal["lvp.candidate_score/v1"] = Field("lvp.candidate_score/v1", alias="schema")
    stage: int = Field(ge=1)
    candidate: int = Field(ge=1, description="1-based candidate index in the stage.")
    seed: int
    score: Fraction
    measured_fraction: Fraction | None = Field(
        None, description="Frames whose hand was measured: detected and not filled in by interpolation."
    )
    camera_stillness: Fraction | None = Field(
        None, description="1 - camera-motion score / its threshold, clipped (the paper filtered camera motion)."
    )
    camera_motion: Finite | None = Field(None, description="The extractor's camera-motion score, pixels.")
    ik_reached_fraction: Fraction | None = Field(None, description="Waypoints the IK reached (executor).")
    joint_limit_margin: Fraction | None = Field(
        None, description="Smallest distance of any commanded joint to its nearer limit over half its range."
    )
    smoothness: Fraction | None = Field(None, description="1 / (1 + mean wrist jerk / jerk scale).")
    mean_jerk: Finite | None = Field(None, description="Mean norm of the wrist's third derivative, m/s^3.")
    weights: dict[str, float] = Field(description="Weight of each component in `score`.")
    problem: str | None = Field(None, description="Why components are missing (extraction or execution failed).")
    chosen: bool = Field(False, description="This candidate continues the plan (highest score; ties: lowest i).")

    model_config = {"populate_by_name": True}


class StageInfo(Contract):
    """`stages/<k>/stage.json`: what produced `stages/<k>/video.mp4`."""

    schema_: Literal["lvp.stage/v1"] = Field("lvp.stage/v1", alias="schema")
    plan_id: str
    stage: int = Field(ge=1, description="1-based stage index.")
    instruction: str
    backend: str
    seed: int
    steps: int
    text_guidance: float
    history_guidance: float
    history_frames: int = Field(description="Leading frames of this stage's video that repeat the previous stage.")
    frames: int = Field(description="Frames in this stage's video, history included.")
    fps: float
    width: int
    height: int
    first_frame: int = Field(description="Index in the plan's video.mp4 of this stage's first new frame.")
    duration_s: float
    backend_state: dict[str, Any] = Field(
        default_factory=dict, description="Backend-specific state the next stage continues from."
    )
    candidate: int | None = Field(
        None, description="Which candidate (1-based) of the stage this is; null when the plan has one sample."
    )
    candidates: list[CandidateScore] = Field(
        default_factory=list, description="In stages/<k>/stage.json of a best-of-N plan: every candidate's score."
    )

    model_config = {"populate_by_name": True}


class TruthFrame(Contract):
    """The hand in one frame, in that frame's camera; `camera_rotation_wxyz` maps it into C0."""

    index: int
    keypoints_cam: Keypoints3 = Field(description="21 keypoints, MediaPipe order, camera frame (OpenCV), meters.")
    wrist_position: Vec3 = Field(description="Camera frame, meters.")
    wrist_quaternion_wxyz: Quat = Field(description="Palm frame (shared.geometry.palm_frame) in the camera frame.")
    camera_rotation_wxyz: Quat = Field(
        [1.0, 0.0, 0.0, 0.0],
        description="Rotation of this frame's camera in C0 (the video's first camera): p_C0 = R p_cam for a point, "
        "R_C0 = R R_cam for a frame. The camera turns about its centre, so positions need no translation. "
        "Identity for a still camera.",
    )
    aperture: Finite = Field(description="Thumb-tip to index-tip distance, meters.")
    closure: Fraction | None = Field(
        None, description="Finger closure of the rendered hand: 0 open .. 1 closed on the object."
    )


class HandTruth(Contract):
    """`stages/<k>/truth.json`, written by the stub backend: the rendered hand's exact 3D state per frame."""

    schema_: Literal["lvp.hand_truth/v1"] = Field("lvp.hand_truth/v1", alias="schema")
    stage: int
    fps: float
    width: int
    height: int
    intrinsics: Intrinsics
    hand: Literal["right", "left"] = "right"
    grasp_close_frames: list[int] = Field(
        description="Frames (indices in this stage's video) at which the hand closes on the object: the first frame "
        "of full closure, where the thumb-index aperture reaches its minimum. Events lie in the stage's new frames."
    )
    grasp_open_frames: list[int] = Field(
        description="Frames (indices in this stage's video) at which the hand releases: the first frame at which "
        "the fingers have begun to open after holding. Events lie in the stage's new frames."
    )
    depth_png: str | None = Field(
        None,
        description="Artifact name of the first frame's depth map: 16-bit PNG, camera z of the drawn hand and forearm "
        "surface in millimetres, 0 where none is drawn.",
    )
    motion: str | None = Field(None, description="Which motion the stub drew, e.g. reach-grasp-lift/from_right.")
    frames: list[TruthFrame]

    model_config = {"populate_by_name": True}
