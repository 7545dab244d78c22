"""Artifacts a planner stage writes: `stages/<k>/stage.json` and, for the stub backend, `stages/<k>/truth.json`."""

from typing import Annotated, Any, Literal

from pydantic import Field

from shared.schemas.common import Contract, Finite, Intrinsics, Quat, Vec3

Keypoints3 = Annotated[list[Vec3], Field(min_length=21, max_length=21)]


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
    closure: Finite | None = Field(
        None, ge=0, le=1, description="Finger closure of the rendered hand: 0 open .. 1 closed on the object."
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
