"""The extraction's results as the `trajectory.json` document (shared.schemas.trajectory.HandTrajectory)."""

from dataclasses import dataclass
from typing import Literal

import numpy as np

from services.extractor.camera_motion import CameraMotionResult
from services.extractor.keypoints import HandTrack
from services.extractor.lifting import LiftedHand
from services.extractor.orientation import rotation_matrices
from services.extractor.retarget_gripper import GripperResult
from services.extractor.retarget_hand import DexterousResult
from services.extractor.smoothing import sign_continuous
from shared.geometry import pose_matrix
from shared.schemas.common import HandSide, Intrinsics
from shared.schemas.trajectory import (
    CameraMotion,
    DexterousRetarget,
    GraspEvent,
    GraspFrame,
    GripperRetarget,
    HandTrajectory,
    Quality,
    Retargeting,
    TrajectoryFrame,
    WristPose,
)

IntrinsicsSource = Literal["request", "default"]


@dataclass(frozen=True)
class Reconstruction:
    """Everything the document is made of, as arrays (T frames)."""

    fps: float
    width: int
    height: int
    intrinsics: Intrinsics
    intrinsics_source: IntrinsicsSource
    hand: HandSide
    track: HandTrack
    measured: np.ndarray
    """(T,) bool: the frame's pose was measured (not filled in)."""
    keypoints_c0: np.ndarray
    """(T, 21, 3) completed and smoothed keypoints in C0, meters; keypoint 0 is the wrist."""
    quaternions_wxyz: np.ndarray
    """(T, 4) completed and smoothed palm rotations in C0, sign-continuous."""
    lifted: LiftedHand
    camera: CameraMotionResult
    dexterous: DexterousResult
    gripper: GripperResult


def longest_gap(detected: np.ndarray) -> int:
    """Longest run of consecutive frames without a detection."""
    longest = run = 0
    for d in detected:
        run = 0 if d else run + 1
        longest = max(longest, run)
    return longest


def mean_jerk(positions: np.ndarray, fps: float) -> float:
    """Mean norm of the third finite difference of positions (T, 3) (meters) in m/s^3; 0 for fewer than 4 frames."""
    if len(positions) < 4:
        return 0.0
    return float(np.linalg.norm(np.diff(positions, n=3, axis=0), axis=1).mean() * fps**3)


def build_trajectory(r: Reconstruction) -> HandTrajectory:
    rotations = rotation_matrices(r.quaternions_wxyz)
    frames = []
    for i in range(len(r.measured)):
        detected = bool(r.track.detected[i])
        wrist = r.keypoints_c0[i, 0]
        frames.append(
            TrajectoryFrame(
                index=i,
                t=i / r.fps,
                detected=detected,
                interpolated=not bool(r.measured[i]),
                measured=bool(r.measured[i]),
                confidence=float(r.track.confidence[i]),
                keypoints_uv=r.track.uv[i].tolist() if detected else None,
                keypoints_cam0=r.keypoints_c0[i].tolist(),
                wrist=WristPose(
                    position=wrist.tolist(),
                    quaternion_wxyz=r.quaternions_wxyz[i].tolist(),
                    matrix=pose_matrix(rotations[i], wrist).tolist(),
                ),
            )
        )
    dex = r.dexterous
    retargeting = Retargeting(
        dexterous=DexterousRetarget(
            hand="inspire_right" if r.hand == "right" else "inspire_left",
            joint_names=dex.joint_names,
            joint_angles=dex.joint_angles.tolist(),
            motor_names=dex.motor_names,
            motor_commands=dex.motor_commands.tolist(),
            fingertip_direction_error_deg=float(np.median(dex.direction_errors_deg())),
        ),
        gripper=GripperRetarget(
            width=r.gripper.width.tolist(),
            events=[GraspEvent(frame=f, kind=kind) for f, kind in r.gripper.events],
            grasp_frames=[
                GraspFrame(frame=g.frame, position=g.position.tolist(), quaternion_wxyz=g.quaternion_wxyz().tolist())
                for g in r.gripper.grasps
            ],
        ),
    )
    camera = CameraMotion(
        score=r.camera.score,
        threshold=r.camera.threshold,
        flagged=r.camera.flagged,
        rotations_wxyz=sign_continuous(r.camera.quaternions_wxyz()).tolist(),
        translation_directions=r.camera.translation_directions.tolist(),
        degenerate_frames=r.camera.degenerate_frames,
    )
    fit, depth = r.lifted.fit, r.lifted.depth
    quality = Quality(
        detection_rate=float(r.track.detected.mean()),
        longest_gap=longest_gap(r.track.detected),
        mean_jerk=mean_jerk(r.keypoints_c0[:, 0], r.fps),
        measured_fraction=float(r.measured.mean()),
        reprojection_px=float(np.median(fit.residual_px[r.measured])),
        hand_length_m=fit.hand_length_m,
        depth_residual_m=depth.residual_m if depth is not None else None,
        depth_unused=r.lifted.depth_unused,
        handedness_score=float(r.track.confidence[r.track.detected].mean()),
    )
    return HandTrajectory(
        fps=r.fps,
        frame_count=len(frames),
        width=r.width,
        height=r.height,
        intrinsics=r.intrinsics,
        intrinsics_source=r.intrinsics_source,
        depth_used=r.lifted.depth_used,
        hand=r.hand,
        frames=frames,
        retargeting=retargeting,
        camera_motion=camera,
        quality=quality,
    )
