"""The evaluation compares in C0: a moving camera's truth is turned back by each frame's camera rotation, and a
truth without camera rotations (the stub's still camera) is taken as it is."""

import numpy as np
from scipy.spatial.transform import Rotation

from services.extractor.evaluation import true_wrist_in_c0
from shared.geometry import palm_frame
from shared.schemas.common import Intrinsics
from shared.schemas.stage import HandTruth

FRAMES = 6


def truth(keypoints_c0: np.ndarray, cameras: Rotation | None) -> HandTruth:
    """A truth document of keypoints given in C0, written in each frame's camera (or C0 itself when None)."""
    frames = []
    for i, k in enumerate(keypoints_c0):
        frame = {"index": i, "aperture": 0.05}
        if cameras is not None:
            k = cameras[i].inv().apply(k)
            frame["camera_rotation_wxyz"] = cameras[i].as_quat(scalar_first=True).tolist()
        frame |= {
            "keypoints_cam": k.tolist(),
            "wrist_position": k[0].tolist(),
            "wrist_quaternion_wxyz": Rotation.from_matrix(palm_frame(k)).as_quat(scalar_first=True).tolist(),
        }
        frames.append(frame)
    return HandTruth.model_validate(
        {
            "stage": 1,
            "fps": 16.0,
            "width": 832,
            "height": 480,
            "intrinsics": Intrinsics(fx=600.0, fy=600.0, cx=416.0, cy=240.0),
            "grasp_close_frames": [],
            "grasp_open_frames": [],
            "frames": frames,
        }
    )


def hand_in_c0(rng: np.random.Generator) -> np.ndarray:
    base = rng.normal(0, 0.04, (21, 3)) + [0.0, 0.0, 0.5]
    return np.stack([base + [0.01 * i, -0.005 * i, 0.0] for i in range(FRAMES)])


def test_moving_camera_truth_is_turned_into_c0() -> None:
    rng = np.random.default_rng(0)
    keypoints = hand_in_c0(rng)
    cameras = Rotation.from_rotvec(np.radians(np.outer(np.linspace(0, 2.5, FRAMES), [0.2, 1.0, 0.05])))
    doc = truth(keypoints, cameras)
    positions, palms = true_wrist_in_c0(doc)
    assert np.allclose(positions, keypoints[:, 0], atol=1e-12)
    expected = Rotation.from_matrix(np.stack([palm_frame(k) for k in keypoints]))
    assert np.degrees((palms.inv() * expected).magnitude()).max() < 1e-9
    own = np.array([f.wrist_position for f in doc.frames])
    assert np.abs(own - keypoints[:, 0]).max() > 5e-3


def test_still_camera_truth_is_unchanged() -> None:
    doc = truth(hand_in_c0(np.random.default_rng(1)), None)
    assert all(f.camera_rotation_wxyz == [1.0, 0.0, 0.0, 0.0] for f in doc.frames)
    positions, palms = true_wrist_in_c0(doc)
    assert np.array_equal(positions, np.array([f.wrist_position for f in doc.frames]))
    stored = Rotation.from_quat([f.wrist_quaternion_wxyz for f in doc.frames], scalar_first=True)
    assert np.degrees((palms.inv() * stored).magnitude()).max() < 1e-9
