"""Grasp intent with hysteresis, gripper width, the pinch grasp frame and precomputed grasp candidates."""

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from services.extractor.retarget_gripper import (
    CANDIDATE_GATE_M,
    GraspCandidate,
    grasp_events,
    pinch_pose,
    retarget_gripper,
)
from services.planner.backends.stub.hand_model import pose_hand
from services.planner.backends.stub.track import min_jerk
from shared.schemas.trajectory import MAX_GRIPPER_WIDTH_M

FPS = 16.0


def aperture_profile(
    close_end: int, open_start: int, frames: int = 49, noise: float = 0.0, seed: int = 0
) -> np.ndarray:
    """Aperture over palm size: open 1.0, closing over 6 frames to 0.3 by `close_end`, opening from `open_start`."""
    t = np.arange(frames, dtype=float)
    closing = min_jerk((t - (close_end - 5)) / 5)
    opening = min_jerk((t - open_start) / 5)
    ratio = 1.0 - 0.7 * closing + 0.7 * opening
    return ratio + np.random.default_rng(seed).normal(0.0, noise, frames)


def test_events_land_where_the_closing_ends_and_the_opening_begins() -> None:
    for close_end, open_start in ((20, 34), (25, 40), (12, 30)):
        closed, events = grasp_events(aperture_profile(close_end, open_start), np.zeros(49), FPS)
        (close, kind_c), (release, kind_o) = events
        assert (kind_c, kind_o) == ("close", "open")
        assert abs(close - close_end) <= 1 and abs(release - open_start) <= 1, events
        assert closed[close:release].all() and not closed[:close].any() and not closed[release:].any()


def test_noise_around_the_thresholds_does_not_flicker() -> None:
    for seed in range(10):
        _, events = grasp_events(aperture_profile(20, 34, noise=0.04, seed=seed), np.zeros(49), FPS)
        assert [kind for _, kind in events] == ["close", "open"], events


def test_a_hand_that_starts_closed_only_opens() -> None:
    ratio = aperture_profile(-10, 22)
    closed, events = grasp_events(ratio, np.zeros(49), FPS)
    assert closed[0] and [kind for _, kind in events] == ["open"] and abs(events[0][0] - 22) <= 1


def test_a_wide_first_reading_of_a_hand_that_starts_closed_makes_no_close_event() -> None:
    # MediaPipe's first frame is its least reliable: one wide-open reading of a held pinch at frame 0.
    ratio = aperture_profile(-10, 30)
    ratio[0] = 1.0
    closed, events = grasp_events(ratio, np.zeros(49), FPS)
    assert closed[0] and [kind for _, kind in events] == ["open"], events


def test_a_closing_hidden_in_unmeasured_frames_is_placed_from_where_the_measurements_resume() -> None:
    ratio = aperture_profile(25, 100)
    measured = np.ones(49, bool)
    measured[12:24] = False  # the closing's first two thirds, filled in with a straight line as the pipeline does
    gap = np.arange(12, 24)
    ratio[gap] = np.interp(gap, [11, 24], ratio[[11, 24]])
    _, [(naive, _)] = grasp_events(ratio, np.zeros(49), FPS)
    _, ((close, kind),) = grasp_events(ratio, np.zeros(49), FPS, measured)
    assert kind == "close" and abs(close - 25) <= 1 and naive < 22, (naive, close)


def test_a_pinch_in_passing_is_no_grasp() -> None:
    ratio = aperture_profile(20, 26)
    speed = np.full(49, 1.2)
    closed, events = grasp_events(ratio, speed, FPS)
    assert events == [] and not closed.any()
    speed[19:24] = 0.05  # the hand stops to grasp
    _, events = grasp_events(ratio, speed, FPS)
    assert [kind for _, kind in events] == ["close", "open"]


def stub_hand(closure: np.ndarray) -> np.ndarray:
    t = len(closure)
    rotation = Rotation.from_euler("x", 200, degrees=True).as_quat(scalar_first=True)
    return pose_hand(np.tile([0.0, 0.0, 0.5], (t, 1)), np.tile(rotation, (t, 1)), closure).keypoints


def test_width_is_zero_while_closed_and_within_the_stroke() -> None:
    ratio = aperture_profile(20, 34)
    closure = np.clip((1.0 - ratio) / 0.7, 0.0, 1.0)
    keypoints = stub_hand(closure)
    palm = np.stack([np.eye(3)] * 49)
    result = retarget_gripper(keypoints, palm, np.zeros(49), ratio, 0.085, "right", FPS)
    assert np.all(result.width[result.closed] == 0.0)
    assert np.all((result.width >= 0.0) & (result.width <= MAX_GRIPPER_WIDTH_M))
    assert result.width[0] > 0.05 and len(result.grasps) == 1


def test_grasp_frame_sits_at_the_pinch_with_closing_and_approach_axes() -> None:
    keypoints = stub_hand(np.array([0.8]))[0]
    palm = Rotation.from_euler("x", 200, degrees=True).as_matrix()
    for hand, sign in (("right", 1.0), ("left", -1.0)):
        pose = pinch_pose(7, keypoints, palm, hand)
        np.testing.assert_allclose(pose.rotation.T @ pose.rotation, np.eye(3), atol=1e-12)
        assert np.linalg.det(pose.rotation) > 0
        np.testing.assert_allclose(pose.position, (keypoints[4] + keypoints[8]) / 2)
        closing = (keypoints[8] - keypoints[4]) / np.linalg.norm(keypoints[8] - keypoints[4])
        np.testing.assert_allclose(pose.rotation[:, 1], closing)
        assert sign * pose.rotation[:, 2] @ palm[:, 2] > 0.9


@dataclass
class FixedCandidates:
    """Candidates known in advance, per frame (a GraspCandidateSource)."""

    by_frame: dict[int, list[GraspCandidate]]

    def candidates(self, frame: int) -> Sequence[GraspCandidate]:
        return self.by_frame.get(frame, [])


def test_a_nearby_candidate_replaces_the_heuristic_grasp_and_a_far_one_does_not() -> None:
    ratio = aperture_profile(20, 34)
    keypoints = stub_hand(np.clip((1.0 - ratio) / 0.7, 0.0, 1.0))
    palm = np.stack([Rotation.from_euler("x", 200, degrees=True).as_matrix()] * 49)
    plain = retarget_gripper(keypoints, palm, np.zeros(49), ratio, 0.085, "right", FPS).grasps[0]
    near = GraspCandidate(plain.position + [0.01, 0.0, 0.0], plain.rotation, 0.9)
    far = GraspCandidate(plain.position + [2 * CANDIDATE_GATE_M, 0.0, 0.0], plain.rotation, 1.0)
    chosen = retarget_gripper(
        keypoints, palm, np.zeros(49), ratio, 0.085, "right", FPS, FixedCandidates({plain.frame: [far, near]})
    ).grasps[0]
    np.testing.assert_allclose(chosen.position, near.position)
    ignored = retarget_gripper(
        keypoints, palm, np.zeros(49), ratio, 0.085, "right", FPS, FixedCandidates({plain.frame: [far]})
    ).grasps[0]
    np.testing.assert_allclose(ignored.position, plain.position)
