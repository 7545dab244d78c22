"""The stub's ground truth artifacts: `truth.json` (HandTruth) and the first frame's `depth.png`."""

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from shared.geometry import INDEX_TIP, THUMB_TIP, palm_frame
from shared.schemas.common import Intrinsics
from shared.schemas.stage import HandTruth, TruthFrame

DEPTH_PNG = "depth.png"
TRUTH_JSON = "truth.json"


def palm_quaternions(keypoints: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """Palm-frame quaternions (T, 4) w x y z of keypoints (T, 21, 3), each sign chosen to agree with the one before;
    the first agrees with `reference` (the previous stage's quaternion of the same frame) when given."""
    matrices = np.stack([palm_frame(k) for k in keypoints])
    quats = Rotation.from_matrix(matrices).as_quat(scalar_first=True)
    previous = reference
    for q in quats:
        if previous is not None and np.dot(q, previous) < 0:
            q *= -1.0
        previous = q
    return quats


def hand_truth(
    stage: int,
    fps: float,
    width: int,
    height: int,
    intrinsics: Intrinsics,
    keypoints: np.ndarray,
    quaternions: np.ndarray,
    closure: np.ndarray,
    close_frames: list[int],
    open_frames: list[int],
    motion: str,
) -> HandTruth:
    """HandTruth of a stage from its keypoints (T, 21, 3) (camera frame, m), palm quaternions (T, 4), closure (T,)."""
    aperture = np.linalg.norm(keypoints[:, THUMB_TIP] - keypoints[:, INDEX_TIP], axis=1)
    frames = [
        TruthFrame(
            index=i,
            keypoints_cam=k.tolist(),
            wrist_position=k[0].tolist(),
            wrist_quaternion_wxyz=q.tolist(),
            aperture=float(a),
            closure=float(c),
        )
        for i, (k, q, a, c) in enumerate(zip(keypoints, quaternions, aperture, closure))
    ]
    return HandTruth(
        stage=stage,
        fps=fps,
        width=width,
        height=height,
        intrinsics=intrinsics,
        grasp_close_frames=close_frames,
        grasp_open_frames=open_frames,
        depth_png=DEPTH_PNG,
        motion=motion,
        frames=frames,
    )


def depth_png(depth: np.ndarray) -> bytes:
    """16-bit PNG of a depth map (H, W) in meters (inf where empty): millimetres, 0 where empty."""
    mm = np.where(np.isfinite(depth), np.rint(np.clip(depth, 0.0, 65.535) * 1000.0), 0).astype(np.uint16)
    ok, data = cv2.imencode(".png", mm)
    if not ok:
        raise RuntimeError("OpenCV could not encode the depth PNG")
    return data.tobytes()
