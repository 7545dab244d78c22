"""The mesh hand's truth files: `lvp.hand_truth/v1` documents and first-frame depth PNGs, like the stub planner's.

Per frame the hand is given in that frame's camera, with the camera's rotation in C0 (the video's first camera);
grasp events are read off the closure the motion script drove the fingers with.
"""

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from shared.geometry import INDEX_TIP, THUMB_TIP, WRIST, palm_frame
from shared.schemas.common import Intrinsics
from shared.schemas.stage import HandTruth, TruthFrame

DEPTH_PNG = "depth.png"


def _continuous(quaternions: np.ndarray) -> np.ndarray:
    """wxyz quaternions (T, 4) with signs flipped so that neighbours have a positive dot product."""
    out = quaternions.copy()
    for i in range(1, len(out)):
        if np.dot(out[i], out[i - 1]) < 0:
            out[i] = -out[i]
    return out


def grasp_events(closure: np.ndarray) -> tuple[list[int], list[int]]:
    """Close frames (the first frame of full closure) and open frames (the first frame below full closure after
    holding) of a closure series (T,), 0 open .. 1 closed."""
    closed = closure >= 1.0
    close = [i for i in range(1, len(closure)) if closed[i] and not closed[i - 1]]
    opened = [i for i in range(1, len(closure)) if closed[i - 1] and not closed[i]]
    return close, opened


def hand_truth(
    stage: int,
    fps: float,
    width: int,
    height: int,
    intrinsics: Intrinsics,
    keypoints_s: np.ndarray,
    cameras_s: Rotation,
    closure: np.ndarray,
    motion: str,
) -> HandTruth:
    """The truth of one video from its keypoints (T, 21, 3) and camera rotations (T,) in the scene frame S
    (p_S = R_t p_t) and the closure per frame."""
    to_c0 = cameras_s[0].inv() * cameras_s
    keypoints = np.stack([cameras_s[i].inv().apply(k) for i, k in enumerate(keypoints_s)])
    palms = _continuous(Rotation.from_matrix(np.stack([palm_frame(k) for k in keypoints])).as_quat(scalar_first=True))
    cameras = _continuous(to_c0.as_quat(scalar_first=True))
    close, opened = grasp_events(closure)
    frames = [
        TruthFrame(
            index=i,
            keypoints_cam=k.tolist(),
            wrist_position=k[WRIST].tolist(),
            wrist_quaternion_wxyz=q.tolist(),
            camera_rotation_wxyz=c.tolist(),
            aperture=float(np.linalg.norm(k[THUMB_TIP] - k[INDEX_TIP])),
            closure=float(s),
        )
        for i, (k, q, c, s) in enumerate(zip(keypoints, palms, cameras, closure))
    ]
    return HandTruth(
        stage=stage,
        fps=fps,
        width=width,
        height=height,
        intrinsics=intrinsics,
        hand="right",
        grasp_close_frames=close,
        grasp_open_frames=opened,
        depth_png=DEPTH_PNG,
        motion=motion,
        frames=frames,
    )


def depth_png(depth_m: np.ndarray) -> bytes:
    """A 16-bit PNG of camera z in millimetres (0 where no hand) from a depth map in meters (H, W)."""
    ok, data = cv2.imencode(".png", np.round(depth_m * 1000).astype(np.uint16))
    assert ok
    return data.tobytes()
