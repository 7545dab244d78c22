"""Camera rotation and translation direction from the background, and the paper's camera-motion score."""

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from services.extractor.camera_motion import SCORE_THRESHOLD, BackgroundTracks, camera_poses, track_background
from services.extractor.lifting import camera_matrix
from tests.extractor.stub_stages import tabletop

K = camera_matrix(640.0, 640.0, 421.0, 236.0)
NO_HAND = np.full((49, 21, 2), np.nan)


def rotating_camera(rotvec_per_frame: np.ndarray, frames: int = 49) -> tuple[np.ndarray, list[Rotation]]:
    """The tabletop seen by a camera turning about its centre: frame t is warped by K R K^-1, R = R_{t<-0}."""
    image = tabletop()
    out, truth = [], []
    for t in range(frames):
        turn = Rotation.from_rotvec(rotvec_per_frame * t)
        warp = K @ turn.as_matrix() @ np.linalg.inv(K)
        out.append(cv2.warpPerspective(image, warp, (832, 480), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT))
        truth.append(turn.inv())  # R_{0<-t}
    return np.stack(out), truth


def test_a_turning_camera_is_recovered_within_a_tenth_of_a_degree_and_flagged() -> None:
    frames, truth = rotating_camera(np.radians([0.05, 0.25, 0.03]))
    motion = camera_poses(track_background(frames, NO_HAND, 16.0), K)
    errors = [np.degrees((Rotation.from_matrix(r).inv() * t).magnitude()) for r, t in zip(motion.rotations, truth)]
    assert max(errors) < 0.1, errors
    assert np.degrees(truth[-1].magnitude()) > 10
    np.testing.assert_array_equal(motion.translation_directions, 0.0)
    assert motion.score > SCORE_THRESHOLD and motion.flagged


def test_a_still_camera_gives_identity_and_a_low_score() -> None:
    rng = np.random.default_rng(0)
    still = np.stack(
        [np.clip(tabletop().astype(int) + rng.integers(-2, 3, tabletop().shape), 0, 255) for _ in range(17)]
    ).astype(np.uint8)
    motion = camera_poses(track_background(still, NO_HAND[:17], 16.0), K)
    np.testing.assert_allclose(motion.rotations, np.eye(3)[None].repeat(17, axis=0), atol=1e-9)
    assert motion.score < 0.2 and not motion.flagged


def test_translation_direction_of_a_moving_camera_over_a_deep_scene() -> None:
    rng = np.random.default_rng(3)
    points = np.c_[rng.uniform(-1.5, 1.5, 400), rng.uniform(-0.9, 0.9, 400), rng.uniform(1.5, 6.0, 400)]
    colours = rng.integers(40, 255, (400, 3))
    direction = np.array([0.8, -0.2, 0.4]) / np.linalg.norm([0.8, -0.2, 0.4])
    frames = []
    for t in range(25):
        image = np.full((480, 832, 3), 30, np.uint8)
        seen = points - direction * 0.01 * t  # camera centre at direction * 1 cm * t, axes fixed
        uv = seen[:, :2] / seen[:, 2:] * 640.0 + [421.0, 236.0]
        for (u, v), z, c in sorted(zip(uv, seen[:, 2], colours), key=lambda item: -item[1]):
            cv2.circle(image, (round(u), round(v)), max(2, int(12 / z)), tuple(int(x) for x in c), -1)
        frames.append(cv2.GaussianBlur(image, (3, 3), 0))
    motion = camera_poses(track_background(np.stack(frames), NO_HAND[:25], 16.0), K)
    angles = np.degrees(np.arccos(np.clip(motion.translation_directions[8:] @ direction, -1, 1)))
    assert np.median(angles) < 5.0, np.median(angles)
    assert np.degrees(Rotation.from_matrix(motion.rotations[-1]).magnitude()) < 0.5


def test_background_points_on_one_line_give_no_motion_and_are_counted_not_raised() -> None:
    # Tracks along one line that move by a couple of pixels (a still camera's jitter on the one edge of a bare
    # wall): OpenCV's five-point solver asserts on them (solvePoly) rather than returning no solution.
    rng = np.random.default_rng(0)
    line = np.c_[np.linspace(10.0, 300.0, 40), np.full(40, 50.0)].astype(np.float32)
    pairs = [(np.empty((0, 2), np.float32), np.empty((0, 2), np.float32))]
    pairs += [(line, (line + rng.normal(0.0, 2.0, line.shape)).astype(np.float32)) for _ in range(4)]
    tracks = BackgroundTracks(np.zeros(5, int), pairs, 320 / 832, 0.0)
    motion = camera_poses(tracks, K)
    np.testing.assert_array_equal(motion.rotations, np.eye(3)[None].repeat(5, axis=0))
    assert motion.degenerate_frames == 4 and not motion.flagged


def test_a_blank_background_gives_no_motion_with_every_frame_counted() -> None:
    blank = np.full((9, 480, 832, 3), 200, np.uint8)
    motion = camera_poses(track_background(blank, NO_HAND[:9], 16.0), K)
    np.testing.assert_array_equal(motion.rotations, np.eye(3)[None].repeat(9, axis=0))
    assert motion.degenerate_frames == 8 and motion.score == 0.0 and not motion.flagged
