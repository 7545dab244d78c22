"""Errors of an extracted trajectory against a ground truth (`lvp.hand_truth/v1`, e.g. the stub planner's).

The truth is in each frame's own camera; its per-frame camera rotation maps it into C0, the frame trajectories are
in (identity for a still camera). All errors are per frame, over every frame of the video (measured or filled in).
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from services.extractor.orientation import palm_rotations
from services.extractor.retarget_hand import FINGERS, InspireRetargeter
from shared.schemas.stage import HandTruth
from shared.schemas.trajectory import HandTrajectory

MIN_PATH_M = 0.03
"""Displacements shorter than this (meters) have no direction worth measuring."""


@dataclass(frozen=True)
class TrajectoryErrors:
    position_m: np.ndarray
    """(T,) wrist position error, meters."""
    displacement_m: np.ndarray
    """(T - 1,) error of the wrist's displacement from the first frame, meters."""
    rotation_deg: np.ndarray
    """(T,) wrist rotation error, degrees."""
    path_direction_deg: np.ndarray
    """Angle between estimated and true displacement from the first frame, degrees, for true displacements of
    at least MIN_PATH_M."""
    event_frames: list[int | None]
    """Per true grasp event, frames to the estimated event of the same kind (estimate - truth); None if missed."""
    extra_events: int
    """Estimated events with no true event of their kind to match."""
    detection_rate: float


def _wrist(doc: HandTrajectory) -> tuple[np.ndarray, np.ndarray]:
    positions = np.array([f.wrist.position for f in doc.frames])
    quaternions = np.array([f.wrist.quaternion_wxyz for f in doc.frames])
    return positions, quaternions


def true_wrist_in_c0(truth: HandTruth) -> tuple[np.ndarray, Rotation]:
    """The true wrist positions (T, 3, meters) and palm frames (T rotations) in C0: each frame's camera-frame
    truth turned by that frame's camera rotation."""
    camera = Rotation.from_quat([f.camera_rotation_wxyz for f in truth.frames], scalar_first=True)
    positions = camera.apply(np.array([f.wrist_position for f in truth.frames]))
    palms = camera * Rotation.from_quat([f.wrist_quaternion_wxyz for f in truth.frames], scalar_first=True)
    return positions, palms


def trajectory_errors(doc: HandTrajectory, truth: HandTruth) -> TrajectoryErrors:
    if doc.frame_count != len(truth.frames):
        raise ValueError(f"trajectory has {doc.frame_count} frames, truth {len(truth.frames)}")
    est_p, est_q = _wrist(doc)
    true_p, true_r = true_wrist_in_c0(truth)
    est_d, true_d = est_p[1:] - est_p[0], true_p[1:] - true_p[0]
    rotation = Rotation.from_quat(est_q, scalar_first=True).inv() * true_r
    long = np.linalg.norm(true_d, axis=1) >= MIN_PATH_M
    cos = np.einsum("ti,ti->t", est_d[long], true_d[long]) / (
        np.linalg.norm(est_d[long], axis=1) * np.linalg.norm(true_d[long], axis=1) + 1e-12
    )
    events, extra = _match_events(doc, truth)
    assert doc.quality is not None
    return TrajectoryErrors(
        position_m=np.linalg.norm(est_p - true_p, axis=1),
        displacement_m=np.linalg.norm(est_d - true_d, axis=1),
        rotation_deg=np.degrees(rotation.magnitude()),
        path_direction_deg=np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))),
        event_frames=events,
        extra_events=extra,
        detection_rate=doc.quality.detection_rate,
    )


def _match_events(doc: HandTrajectory, truth: HandTruth) -> tuple[list[int | None], int]:
    assert doc.retargeting is not None
    estimated = [(e.frame, e.kind) for e in doc.retargeting.gripper.events]
    offsets: list[int | None] = []
    used: set[int] = set()
    for kind, frames in (("close", truth.grasp_close_frames), ("open", truth.grasp_open_frames)):
        for frame in frames:
            candidates = [(abs(f - frame), i, f) for i, (f, k) in enumerate(estimated) if k == kind and i not in used]
            if not candidates:
                offsets.append(None)
                continue
            _, i, f = min(candidates)
            used.add(i)
            offsets.append(f - frame)
    return offsets, len(estimated) - len(used)


def fingertip_direction_errors(doc: HandTrajectory, truth: HandTruth, retargeter: InspireRetargeter) -> np.ndarray:
    """(T, 5) angle (degrees) between the robot's finger directions, from the trajectory's joint angles, and the
    true human finger directions, each in its own palm frame (thumb, index, middle, ring, pinky)."""
    assert doc.retargeting is not None
    dex = doc.retargeting.dexterous
    order = [dex.joint_names.index(name) for name in retargeter.joint_names]
    keypoints = np.array([f.keypoints_cam for f in truth.frames])
    bases, tips = [f[1] for f in FINGERS], [f[2] for f in FINGERS]
    human = np.einsum("tji,tfj->tfi", palm_rotations(keypoints), keypoints[:, tips] - keypoints[:, bases])
    human /= np.linalg.norm(human, axis=2, keepdims=True)
    angles = np.array(dex.joint_angles)[:, order]
    robot = np.stack([retargeter.directions_at(q) for q in angles])
    return np.degrees(np.arccos(np.clip(np.einsum("tfi,tfi->tf", human, robot), -1.0, 1.0)))


def true_pixels(truth: HandTruth) -> np.ndarray:
    """(T, 21, 2) the true keypoints projected into each frame with the truth's intrinsics, pixels."""
    k = truth.intrinsics
    points = np.array([f.keypoints_cam for f in truth.frames])
    return points[..., :2] / points[..., 2:] * [k.fx, k.fy] + [k.cx, k.cy]


def in_view(truth: HandTruth) -> np.ndarray:
    """(T,) bool: all 21 true keypoints project inside the frame (the hand is fully in view)."""
    depth = np.array([f.keypoints_cam for f in truth.frames])[..., 2]
    u, v = np.moveaxis(true_pixels(truth), -1, 0)
    return np.all((depth > 0) & (u >= 0) & (u < truth.width) & (v >= 0) & (v < truth.height), axis=1)


@dataclass(frozen=True)
class Figures:
    """Issue 10's figures over a set of videos: frame shares over the frames where the hand is fully in view,
    errors pooled over every frame of every video, then the median."""

    detected: float
    measured: float
    position_m: float
    displacement_m: float
    rotation_deg: float
    depth_position_m: float | None
    event_offsets: list[int | None]
    extra_events: int
    fingertip_deg: float
    failed_videos: int
    """Videos the extraction failed on (no hand found): their frames count as neither detected nor measured."""


def figures(
    truths: list[HandTruth],
    docs: list[HandTrajectory],
    depth_docs: list[HandTrajectory] | None,
    retargeter: InspireRetargeter,
    failed: list[HandTruth] | None = None,
) -> Figures:
    """Figures of trajectories `docs` (true intrinsics) and `depth_docs` (with the first frame's depth) of the
    videos whose truths are `truths`, and of the videos whose extraction failed (`failed`, their truths)."""
    errors = [trajectory_errors(doc, truth) for doc, truth in zip(docs, truths)]
    views = [in_view(truth) for truth in truths]
    lost = [np.zeros(int(in_view(truth).sum()), bool) for truth in failed or []]
    detected = np.concatenate([np.array([f.detected for f in d.frames])[v] for d, v in zip(docs, views)] + lost)
    measured = np.concatenate([np.array([f.measured for f in d.frames])[v] for d, v in zip(docs, views)] + lost)
    depth = None
    if depth_docs is not None:
        depth = float(
            np.median(np.concatenate([trajectory_errors(d, t).position_m for d, t in zip(depth_docs, truths)]))
        )
    tips = np.concatenate([fingertip_direction_errors(d, t, retargeter) for d, t in zip(docs, truths)])
    return Figures(
        detected=float(detected.mean()),
        measured=float(measured.mean()),
        position_m=float(np.median(np.concatenate([e.position_m for e in errors]))),
        displacement_m=float(np.median(np.concatenate([e.displacement_m for e in errors]))),
        rotation_deg=float(np.median(np.concatenate([e.rotation_deg for e in errors]))),
        depth_position_m=depth,
        event_offsets=[o for e in errors for o in e.event_frames],
        extra_events=sum(e.extra_events for e in errors),
        fingertip_deg=float(np.median(tips)),
        failed_videos=len(failed or []),
    )
