"""The second test hand's videos agree with their truth, and MediaPipe sees the hand in them."""

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from services.extractor.evaluation import true_wrist_in_c0
from services.extractor.keypoints import HandKeypointDetector
from services.extractor.lifting import decode_depth_png
from shared.geometry import project
from shared.settings import get_settings
from shared.video import decode_frames
from tests.extractor.stub_stages import StubStage
from tests.mesh_hand.anatomy import HAND_LENGTH_MM, hand_dimensions
from tests.mesh_hand.camera_path import PAN_DEG
from tests.mesh_hand.kinematics import FINGER_KEYPOINTS, THUMB_KEYPOINTS
from tests.mesh_hand.motion import CLOSED_NARROW, CLOSED_WIDE, CLOSING_FRAMES, OPEN
from tests.mesh_hand.stages import make_mesh_stages

PAN_SEED, SHAKE_SEED = 1, 2
"""seed % 3 picks the camera: 1 pans, 2 pans and shakes; seed 1 also has a release stage."""
CHAINS = [(0, *FINGER_KEYPOINTS[name]) for name in FINGER_KEYPOINTS] + [(0, *THUMB_KEYPOINTS)]


@pytest.fixture(scope="module")
def stages() -> list[StubStage]:
    return make_mesh_stages(PAN_SEED, with_release=True) + make_mesh_stages(SHAKE_SEED)


def keypoints(stage: StubStage) -> np.ndarray:
    return np.array([f.keypoints_cam for f in stage.truth.frames])


def pixels(stage: StubStage, points: np.ndarray) -> np.ndarray:
    k = stage.truth.intrinsics
    return project(points, k.fx, k.fy, k.cx, k.cy)


def test_bones_keep_their_length(stages: list[StubStage]) -> None:
    for stage in stages:
        k = keypoints(stage)
        for chain in CHAINS:
            lengths = np.linalg.norm(np.diff(k[:, list(chain)], axis=1), axis=2)
            assert np.ptp(lengths, axis=0).max() < 1e-9


def test_hand_length_is_the_survey_percentile() -> None:
    """Wrist to middle knuckle plus the middle finger's bones: the survey's hand length, for every size."""
    for size, mm in HAND_LENGTH_MM.items():
        dims = hand_dimensions(size)
        length = np.linalg.norm(dims.knuckles["middle"]) + sum(dims.finger_bones["middle"])
        assert abs(1000 * length - mm) < 1.0, size


def test_closure_poses_stay_in_anatomical_limits() -> None:
    for closed in (CLOSED_NARROW, CLOSED_WIDE):
        for t in np.linspace(0, 1, 11):
            OPEN.blend(closed, t).check_limits()


def test_every_keypoint_stays_in_view(stages: list[StubStage]) -> None:
    for stage in stages:
        uv = pixels(stage, keypoints(stage).reshape(-1, 3))
        assert uv.min() > 0 and uv[:, 0].max() < stage.truth.width and uv[:, 1].max() < stage.truth.height


def test_keypoints_project_onto_the_hand_and_depth_matches(stages: list[StubStage]) -> None:
    """In the first frame every keypoint the held object does not hide lies on the rendered hand, and the hand's
    surface around the wrist is a few centimetres in front of the wrist joint's centre."""
    for stage in stages:
        depth = decode_depth_png(stage.depth_png, (stage.truth.height, stage.truth.width))
        hand = cv2.dilate((depth > 0).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        first = keypoints(stage)[0]
        u, v = np.round(pixels(stage, first)).astype(int).T
        assert hand[v, u].mean() >= 0.9, f"stage {stage.stage}: {np.flatnonzero(~hand[v, u])} off the hand"
        window = depth[v[0] - 3 : v[0] + 4, u[0] - 3 : u[0] + 4]
        surface = np.median(window[window > 0])
        assert first[0, 2] - 0.035 < surface < first[0, 2] + 0.005


def test_grasp_frames_match_closure_and_aperture(stages: list[StubStage]) -> None:
    events = 0
    for stage in stages:
        truth = stage.truth
        closure = np.array([f.closure for f in truth.frames])
        aperture = np.array([f.aperture for f in truth.frames])
        assert np.allclose(aperture, np.linalg.norm(keypoints(stage)[:, 4] - keypoints(stage)[:, 8], axis=1))
        for frame in truth.grasp_close_frames:
            assert closure[frame] == 1 and closure[frame - 1] < 1
            assert aperture[frame] <= aperture.min() + 1e-9
            assert np.all(np.diff(aperture[frame - CLOSING_FRAMES : frame + 1]) < 0)
        for frame in truth.grasp_open_frames:
            assert closure[frame] < 1 and closure[frame - 1] == 1
            assert np.all(np.diff(aperture[frame - 1 : frame + CLOSING_FRAMES]) > 0)
        events += len(truth.grasp_close_frames) + len(truth.grasp_open_frames)
        assert all(0 < f < len(truth.frames) for f in truth.grasp_close_frames + truth.grasp_open_frames)
    assert events == 3


def test_camera_rotation_maps_the_truth_into_the_first_camera(stages: list[StubStage]) -> None:
    """The wrist holds still in the scene while the fingers close: in C0 it stays put, while in each frame's own
    panning camera it moves; and the background of the last frame, turned back by the truth's camera rotation,
    lands on the first frame's."""
    stage = stages[0]
    truth = stage.truth
    close = truth.grasp_close_frames[0]
    c0, _ = true_wrist_in_c0(truth)
    own = np.array([f.wrist_position for f in truth.frames])
    hold = slice(close - CLOSING_FRAMES + 1, close + 3)
    assert np.ptp(c0[hold], axis=0).max() < 1e-9
    assert np.ptp(own[hold], axis=0).max() > 1e-4
    last = Rotation.from_quat(truth.frames[-1].camera_rotation_wxyz, scalar_first=True)
    assert PAN_DEG[0] * 0.9 < np.degrees(last.magnitude()) < PAN_DEG[1] * 1.1

    frames = decode_frames(stage.video)
    k = truth.intrinsics
    km = np.array([[k.fx, 0, k.cx], [0, k.fy, k.cy], [0, 0, 1]])
    # A pixel x of the last frame shows the ray K R K^-1 x of the first.
    to_first = km @ last.as_matrix() @ np.linalg.inv(km)
    back = cv2.warpPerspective(frames[-1], to_first, (truth.width, truth.height))
    far = np.ones((truth.height, truth.width), np.uint8)
    for i in (0, -1):
        for u, v in pixels(stage, keypoints(stage)[i]):
            cv2.circle(far, (int(u), int(v)), 160, 0, -1)
    far &= cv2.warpPerspective(np.ones_like(far), to_first, (truth.width, truth.height))
    far = cv2.erode(far, np.ones((9, 9), np.uint8)) > 0
    assert far.sum() > 5000

    def gap(image: np.ndarray) -> float:
        return float(np.abs(image.astype(float) - frames[0])[far].mean())

    assert gap(back) < 0.5 * gap(frames[-1])


def test_mediapipe_detects_the_mesh_hand(stages: list[StubStage]) -> None:
    """Issue 10's precondition on the 50th percentile hand: detected in >= 95% of the frames (all in view), here on
    a hand from the right (palm side toward the camera) and one from the far left."""
    detector = HandKeypointDetector(get_settings().hand_model)
    try:
        for stage in (s for s in stages if s.stage == 1):
            track = detector.track(decode_frames(stage.video), stage.truth.fps, "right")
            assert track.detected.mean() >= 0.95, f"seed {stage.seed}: {track.detected.mean():.2f}"
    finally:
        detector.close()
