"""Metric lifting by the articulated hand fit: exact on the model's own keypoints, robust to one bad landmark,
within the joint limits, the size from the prior or from a depth map over the hand's area."""

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from services.extractor import hand_skeleton as skeleton
from services.extractor.depth_fit import DepthFit, DepthUnused, fit_depth, surface_depth
from services.extractor.hand_fit import fit_hand
from services.extractor.keypoints import HandTrack
from services.extractor.lifting import LiftConfig, LiftedHand, camera_matrix, decode_depth_png, lift
from shared.errors import InvalidInput
from shared.geometry import palm_frame, project

K = camera_matrix(640.0, 640.0, 421.0, 236.0)
FPS = 16.0


def model_hand(frames: int = 10, left: bool = False, length: float = skeleton.HAND_LENGTH_M) -> np.ndarray:
    """(T, 21, 3) keypoints of the model hand turning, moving away and closing, camera frame, meters."""
    t = np.linspace(0.0, 1.0, frames)
    rotation = Rotation.from_rotvec(t[:, None] * [0.3, 0.5, -0.4]) * Rotation.from_euler("x", 200, degrees=True)
    position = np.c_[-0.05 + 0.1 * t, 0.02 * t, 0.45 + 0.2 * t]
    angles = skeleton.REST + t[:, None] * (np.r_[0.1, 0.4, 0.3, 0.3, [0.05, 0.6, 0.5] * 4] - skeleton.REST)
    local = skeleton.keypoints(angles, length, left)
    return np.einsum("tij,tkj->tki", rotation.as_matrix(), local) + position[:, None]


def track_of(truth: np.ndarray, camera: np.ndarray = K) -> HandTrack:
    """MediaPipe's track of the `truth` keypoints (T, 21, 3) seen through the `camera` matrix, exact."""
    uv = np.stack([project(k, camera[0, 0], camera[1, 1], camera[0, 2], camera[1, 2]) for k in truth])
    world = truth - truth.mean(axis=1, keepdims=True)
    return HandTrack(uv, world, np.ones(len(truth)), np.ones(len(truth), bool), 0.0)


def shrink(track: HandTrack, frame: int, factor: float) -> None:
    """Shrink one frame's 2D keypoints about their centre: MediaPipe misjudging the hand's size there."""
    centre = track.uv[frame].mean(axis=0)
    track.uv[frame] = centre + factor * (track.uv[frame] - centre)


def depth_errors_of_a_shrink(truth: np.ndarray, frame: int, factor: float) -> tuple[float, LiftedHand, float]:
    """The model hand's track with one frame shrunk (`shrink`): that frame's wrist depth error (m) as fitted alone,
    the lifted hand, and its wrist depth error there once lifted."""
    track = track_of(truth)
    shrink(track, frame, factor)
    fitted = fit_hand(track.uv, track.world, track.detected, K)
    lifted = lift(track, K, "right", FPS)
    true_depth = truth[frame, 0, 2]
    return fitted.keypoints[frame, 0, 2] - true_depth, lifted, lifted.keypoints[frame, 0, 2] - true_depth


def seen_only(track: HandTrack, detected: np.ndarray) -> HandTrack:
    """The track with the frames not `detected` (T,) lost, NaN as MediaPipe leaves them."""
    uv, world = track.uv.copy(), track.world.copy()
    uv[~detected], world[~detected] = np.nan, np.nan
    return HandTrack(uv, world, track.confidence, detected, 0.0)


@pytest.mark.parametrize("hand", ["right", "left"])
def test_the_models_own_keypoints_are_lifted_exactly(hand: str) -> None:
    truth = model_hand(left=hand == "left")
    lifted = lift(track_of(truth), K, hand, FPS)
    # Within 3 mm, not exactly: the weak pull toward the relaxed pose bends the closing fingers a little less.
    np.testing.assert_allclose(lifted.keypoints, truth, atol=3e-3)
    np.testing.assert_allclose(lifted.rotations, [palm_frame(k) for k in truth], atol=2e-2)
    assert lifted.measured.all() and not lifted.depth_used
    assert np.nanmax(lifted.fit.residual_px) < 0.5


def test_the_hand_size_prior_sets_the_scale() -> None:
    truth = model_hand(length=1.1 * skeleton.HAND_LENGTH_M)
    lifted = lift(track_of(truth), K, "right", FPS, config=LiftConfig(hand_length_m=1.1 * skeleton.HAND_LENGTH_M))
    np.testing.assert_allclose(lifted.keypoints, truth, atol=3e-3)
    assert lifted.fit.hand_length_m == pytest.approx(1.1 * skeleton.HAND_LENGTH_M)


def test_one_misplaced_landmark_does_not_tilt_the_hand() -> None:
    truth = model_hand()
    track = track_of(truth)
    track.uv[:, 0] += (0.0, -13.0)  # the wrist landmark 13 px toward the fingers (issue 10), every frame
    lifted = lift(track, K, "right", FPS)
    assert np.linalg.norm(lifted.keypoints[:, 9] - truth[:, 9], axis=1).max() < 0.015
    turn = Rotation.from_matrix(lifted.rotations).inv() * Rotation.from_matrix([palm_frame(k) for k in truth])
    # At full weight the wrist would tilt the palm by 13 degrees; the five-point palm of the first extractor read
    # the whole shortening as a tilt (about 17 degrees).
    assert np.degrees(turn.magnitude()).max() < 8.0


def test_a_frame_whose_landmarks_shrank_keeps_its_neighbours_depth() -> None:
    """MediaPipe misjudges a hand's size in single frames; the fit would read the shrink as the hand moving away."""
    truth = model_hand(12)
    fitted_error, lifted, lifted_error = depth_errors_of_a_shrink(truth, 6, 0.85)
    assert fitted_error > 0.06
    assert abs(lifted_error) < 0.025
    np.testing.assert_allclose(lifted.keypoints[[0, 11]], truth[[0, 11]], atol=3e-3)


def test_a_still_start_gives_the_first_frame_its_median_depth() -> None:
    """Every displacement is measured from the first frame: MediaPipe misjudging the hand's size there by 2% would
    move the whole trajectory by a centimetre. (A hand moving along the ray from the first frame on keeps its own
    first frame: the models' own keypoints are lifted exactly above.)"""
    moving = model_hand(10)
    truth = np.concatenate([np.repeat(moving[:1], 8, axis=0), moving])  # still for START_S, then moving
    fitted_error, lifted, lifted_error = depth_errors_of_a_shrink(truth, 0, 0.98)
    assert fitted_error > 0.007
    assert abs(lifted_error) < 0.002
    np.testing.assert_allclose(lifted.keypoints[8:], truth[8:], atol=3e-3)


def test_a_hand_first_seen_after_the_start_is_lifted() -> None:
    truth = model_hand(14)
    track = track_of(truth)
    detected = np.arange(14) >= 9  # none of START_S's frames
    lifted = lift(seen_only(track, detected), K, "right", FPS)
    np.testing.assert_allclose(lifted.keypoints[detected], truth[detected], atol=3e-3)


def test_a_frame_no_hand_explains_is_not_measured() -> None:
    truth = model_hand()
    track = track_of(truth)
    rng = np.random.default_rng(0)
    track.uv[4] = track.uv[4].mean(axis=0) + rng.normal(0.0, 40.0, (21, 2))
    lifted = lift(track, K, "right", FPS)
    assert lifted.measured.tolist() == [i != 4 for i in range(10)]


def test_a_hand_through_a_one_degree_field_of_view_is_lifted() -> None:
    """A telephoto view: the model hand 37 m away through a lens with a 1 degree field of view, as large in the image
    as at 0.5 m through the test camera's. SQPnP refuses its keypoints (an assertion on their spread), and the fit
    starts from another solver's pose instead."""
    focal = 416.0 / np.tan(np.radians(0.5))
    narrow = camera_matrix(focal, focal, K[0, 2], K[1, 2])
    truth = model_hand() + [0.0, 0.0, 0.5 * focal / K[0, 0] - 0.5]
    lifted = lift(track_of(truth, narrow), narrow, "right", FPS)
    assert lifted.measured.all()
    np.testing.assert_allclose(lifted.keypoints[:, 0, 2], truth[:, 0, 2], rtol=0.01)


def test_fingers_bend_only_toward_the_palm_within_their_limits() -> None:
    truth = model_hand()
    track = track_of(truth)
    rng = np.random.default_rng(1)
    track.uv[:] += rng.normal(0.0, 3.0, track.uv.shape)
    fit = fit_hand(track.uv, track.world, track.detected, K)
    assert np.all(fit.angles >= skeleton.LOWER - 1e-9) and np.all(fit.angles <= skeleton.UPPER + 1e-9)
    assert np.median(np.linalg.norm(fit.keypoints[:, 0] - truth[:, 0], axis=1)) < 0.02


def test_undetected_frames_stay_nan() -> None:
    truth = model_hand()
    track = track_of(truth)
    detected = track.detected.copy()
    detected[[0, 5]] = False
    lifted = lift(seen_only(track, detected), K, "right", FPS)
    assert np.isnan(lifted.keypoints[[0, 5]]).all() and np.isfinite(lifted.keypoints[detected]).all()
    assert not lifted.measured[[0, 5]].any() and lifted.measured[detected].all()


def rendered_depth(keypoints: np.ndarray, length: float, background_m: float | None = None) -> np.ndarray:
    """The depth map (H, W), meters, of the model hand's skin surface, 0 (or a wall at `background_m`) elsewhere."""
    depth = np.full((480, 832), background_m or 0.0)
    uv = project(keypoints, K[0, 0], K[1, 1], K[0, 2], K[1, 2])
    (u0, v0), (u1, v1) = np.maximum(uv.min(axis=0) - 40, 0).astype(int), (uv.max(axis=0) + 40).astype(int)
    v, u = np.mgrid[v0 : min(v1, 480), u0 : min(u1, 832)]
    rays = np.stack([(u.ravel() - K[0, 2]) / K[0, 0], (v.ravel() - K[1, 2]) / K[1, 1], np.ones(u.size)], axis=1)
    hand = surface_depth(rays, keypoints, skeleton.SKIN_DEPTH_M * length / skeleton.HAND_LENGTH_M)
    depth[v.ravel()[np.isfinite(hand)], u.ravel()[np.isfinite(hand)]] = hand[np.isfinite(hand)]
    return depth


@pytest.mark.parametrize("background_m", [None, 0.9])
def test_first_frame_depth_over_the_hand_sets_the_scale_of_the_whole_video(background_m: float | None) -> None:
    length = 1.2 * skeleton.HAND_LENGTH_M
    truth = model_hand(length=length)
    lifted = lift(track_of(truth), K, "right", FPS, rendered_depth(truth[0], length, background_m))
    assert lifted.depth_used and lifted.depth is not None
    assert lifted.depth.size == pytest.approx(1.2, rel=5e-3) and lifted.depth.residual_m < 0.002
    np.testing.assert_allclose(lifted.depth.wrist, truth[0, 0], atol=2e-3)
    np.testing.assert_allclose(lifted.keypoints, truth, atol=3e-3)
    assert lifted.fit.hand_length_m == pytest.approx(length, rel=5e-3)


@pytest.mark.parametrize("axis", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
def test_first_frame_depth_undoes_a_tilt_the_keypoints_misread(axis: list[float]) -> None:
    """The first frame's fit tilted 15 degrees about its centre and 10 % too large: the depth map over the hand's
    area (with the 2D keypoints holding it in the image) puts its wrist back where it is."""
    truth = model_hand()
    centre = truth[0].mean(axis=0)
    tilted = 1.1 * ((truth[0] - centre) @ Rotation.from_rotvec(np.radians(15) * np.array(axis)).as_matrix().T + centre)
    depth = rendered_depth(truth[0], skeleton.HAND_LENGTH_M)
    fit = fit_depth(tilted, track_of(truth).uv[0], skeleton.HAND_LENGTH_M, depth, K)
    assert isinstance(fit, DepthFit)
    np.testing.assert_allclose(fit.wrist, truth[0, 0], atol=4e-3)
    assert abs(tilted[0, 2] - truth[0, 0, 2]) > 0.02
    # The hand's size undone as well, and its surface on the depth map's to within 2 mm over the hand's area.
    assert fit.size == pytest.approx(1 / 1.1, rel=0.01)
    assert fit.residual_m < 0.002


def test_depth_needs_enough_of_the_hands_pixels() -> None:
    truth = model_hand()
    depth = rendered_depth(truth[0], skeleton.HAND_LENGTH_M)
    sparse = np.zeros_like(depth)
    sparse[::40, ::40] = depth[::40, ::40]
    unused = fit_depth(truth[0], track_of(truth).uv[0], skeleton.HAND_LENGTH_M, sparse, K)
    assert isinstance(unused, DepthUnused) and "hand pixels have a depth, 30 needed" in unused.reason
    lifted = lift(track_of(truth), K, "right", FPS, sparse)
    assert not lifted.depth_used and lifted.depth_unused == unused.reason


@pytest.mark.parametrize("unit", [0.1, 0.01])
def test_a_depth_map_in_other_units_is_not_used(unit: float) -> None:
    """Centimetres or decimetres where millimetres go: the map puts the hand at a tenth (a hundredth) of its depth,
    which the scale was clamped to 0.6 of the prior's before, with depth_used true. Now it is not used, and the
    reason asks about the units."""
    truth = model_hand()
    depth = unit * rendered_depth(truth[0], skeleton.HAND_LENGTH_M)
    lifted = lift(track_of(truth), K, "right", FPS, depth)
    assert not lifted.depth_used
    assert lifted.depth_unused is not None and "is it in millimetres" in lifted.depth_unused
    np.testing.assert_allclose(lifted.keypoints, lift(track_of(truth), K, "right", FPS).keypoints)
    assert lift(track_of(truth), K, "right", FPS).depth_unused is None


def test_a_depth_map_of_noise_is_not_used() -> None:
    """Depths drawn at random over the frame (0-65 m): the pose refinement slides the hand off every pixel it could
    fit, so no depth explains the hand, and the video keeps the prior's scale."""
    truth = model_hand()
    noise = np.random.default_rng(0).uniform(0.0, 65.535, (480, 832))
    lifted = lift(track_of(truth), K, "right", FPS, noise)
    assert not lifted.depth_used and lifted.depth_unused is not None and lifted.measured.all()
    np.testing.assert_allclose(lifted.keypoints, lift(track_of(truth), K, "right", FPS).keypoints)


def test_depth_is_not_used_when_the_first_frame_has_no_hand() -> None:
    """The depth map shows the first frame; without the hand there, nothing ties it to a later frame's fit."""
    truth = model_hand()
    track = track_of(truth)
    detected = track.detected.copy()
    detected[0] = False
    uv = np.where(detected[:, None, None], track.uv, np.nan)
    lifted = lift(
        HandTrack(uv, track.world, track.confidence, detected, 0.0),
        K,
        "right",
        FPS,
        rendered_depth(truth[0], skeleton.HAND_LENGTH_M),
    )
    assert not lifted.depth_used and lifted.measured[1:].all()
    assert lifted.depth_unused == "the hand model did not explain the first frame's keypoints"


def test_depth_png_is_checked() -> None:
    good = cv2.imencode(".png", np.full((480, 832), 600, np.uint16))[1].tobytes()
    np.testing.assert_allclose(decode_depth_png(good, (480, 832)), 0.6)
    with pytest.raises(InvalidInput, match="832x480 but the video is 640x480"):
        decode_depth_png(good, (480, 640))
    eight_bit = cv2.imencode(".png", np.full((480, 832), 60, np.uint8))[1].tobytes()
    with pytest.raises(InvalidInput, match="16-bit single-channel PNG in millimetres, got uint8"):
        decode_depth_png(eight_bit, (480, 832))
    with pytest.raises(InvalidInput, match="not a readable PNG"):
        decode_depth_png(b"not a png", (480, 832))
