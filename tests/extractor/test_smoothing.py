"""Temporal completion and the causal Savitzky-Golay filter."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from services.extractor.smoothing import (
    SmoothingConfig,
    causal_savgol,
    fill_positions,
    fill_rotations,
    rotation_inliers,
    running_median,
    sign_continuous,
    smooth_rotations,
)


def test_output_at_t_does_not_change_when_later_frames_change() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(40, 3))
    config = SmoothingConfig(window=9, order=2)
    y = causal_savgol(x, config)
    for t in (0, 5, 17, 38):
        changed = x.copy()
        changed[t + 1 :] += rng.normal(scale=10.0, size=changed[t + 1 :].shape)
        np.testing.assert_array_equal(causal_savgol(changed, config)[: t + 1], y[: t + 1])
        assert not np.allclose(causal_savgol(changed, config)[t + 1 :], y[t + 1 :])


@pytest.mark.parametrize(("window", "order"), [(9, 2), (5, 1), (13, 3)])
def test_polynomials_up_to_the_order_pass_without_lag(window: int, order: int) -> None:
    t = np.linspace(0.0, 3.0, 49)[:, None]
    x = np.hstack([1.0 + 0.5 * t**order, -2.0 * t, np.ones_like(t)])
    np.testing.assert_allclose(causal_savgol(x, SmoothingConfig(window, order)), x, atol=1e-9)


def test_filter_reduces_noise() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(2000, 1))
    assert causal_savgol(x, SmoothingConfig(9, 2))[20:].std() < 0.85 * x[20:].std()


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="order must be in 0..window-1"):
        SmoothingConfig(window=5, order=5)
    with pytest.raises(ValueError, match="window must be at least 1"):
        SmoothingConfig(window=0, order=0)


def test_gaps_are_interpolated_and_ends_held() -> None:
    positions = np.full((8, 3), np.nan)
    valid = np.array([False, False, True, False, False, True, False, False])
    positions[2] = [0.0, 0.0, 1.0]
    positions[5] = [0.3, -0.3, 1.6]
    filled = fill_positions(positions, valid)
    np.testing.assert_allclose(filled[:3], [[0.0, 0.0, 1.0]] * 3)
    np.testing.assert_allclose(filled[3], [0.1, -0.1, 1.2])
    np.testing.assert_allclose(filled[4], [0.2, -0.2, 1.4])
    np.testing.assert_allclose(filled[5:], [[0.3, -0.3, 1.6]] * 3)


def test_rotation_gaps_are_slerped_the_short_way_with_signs_made_continuous() -> None:
    start = Rotation.from_euler("z", 10, degrees=True)
    end = Rotation.from_euler("z", 70, degrees=True)
    q = np.zeros((7, 4))
    valid = np.array([True, False, False, True, False, False, False])
    q[0] = start.as_quat(scalar_first=True)
    q[3] = -end.as_quat(scalar_first=True)  # the same rotation with the other sign
    filled = fill_rotations(q, valid)
    angles = Rotation.from_quat(filled, scalar_first=True).as_euler("zyx", degrees=True)[:, 0]
    np.testing.assert_allclose(angles, [10, 30, 50, 70, 70, 70, 70], atol=1e-6)
    assert np.all(np.einsum("ti,ti->t", filled[1:], filled[:-1]) > 0)


def test_sign_continuity_flips_every_other_sign_back() -> None:
    base = Rotation.from_euler("xyz", np.linspace(0, 1, 20)[:, None] * [30, 10, 5], degrees=True)
    q = base.as_quat(scalar_first=True)
    flipped = q * np.where(np.arange(20) % 3 == 1, -1.0, 1.0)[:, None]
    np.testing.assert_allclose(sign_continuous(flipped), q * np.sign(flipped[0, 0] * q[0, 0]))


def test_smoothed_quaternions_are_unit_and_follow_a_flipping_input() -> None:
    truth = Rotation.from_rotvec(np.linspace(0, 1, 30)[:, None] * [0.0, 0.0, np.pi / 2])
    q = truth.as_quat(scalar_first=True) * np.where(np.arange(30) % 2, -1.0, 1.0)[:, None]
    smoothed = smooth_rotations(q, SmoothingConfig())
    np.testing.assert_allclose(np.linalg.norm(smoothed, axis=1), 1.0)
    error = (Rotation.from_quat(smoothed, scalar_first=True).inv() * truth).magnitude()
    assert np.degrees(error).max() < 0.5


def test_palms_turned_the_wrong_way_are_filled_in_and_smooth_turns_kept() -> None:
    # A palm turning 60 deg over 40 frames, three of its frames (two of them adjacent) seen turned 150 deg from
    # the truth, signs flipped at random, and a gap in the measurements.
    truth = Rotation.from_rotvec(np.linspace(0, 1, 40)[:, None] * [0.0, np.pi / 3, 0.0])
    seen = truth.as_quat(scalar_first=True)
    wrong = [10, 25, 26]
    seen[wrong] = (truth[wrong] * Rotation.from_rotvec([np.radians(150), 0.0, 0.0])).as_quat(scalar_first=True)
    seen *= np.where(np.random.default_rng(0).random(40) < 0.5, -1.0, 1.0)[:, None]
    valid = np.ones(40, bool)
    valid[30:33] = False
    kept = rotation_inliers(seen, valid)
    np.testing.assert_array_equal(np.flatnonzero(valid & ~kept), wrong)
    smoothed = smooth_rotations(fill_rotations(seen, kept), SmoothingConfig())
    error = np.degrees((Rotation.from_quat(smoothed, scalar_first=True).inv() * truth).magnitude())
    assert error.max() < 1.0
    unfiltered = smooth_rotations(fill_rotations(seen, valid), SmoothingConfig())
    assert np.degrees((Rotation.from_quat(unfiltered, scalar_first=True).inv() * truth).magnitude()).max() > 20


def test_rotation_inliers_keep_every_valid_frame_rather_than_none() -> None:
    # Three rotations half a turn from each other: their mean is more than 45 deg from each of them.
    q = np.eye(4)[:3] + 0.05 * np.array([1.0, 1.0, 1.0, 0.0])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    np.testing.assert_array_equal(rotation_inliers(q, np.ones(3, bool)), [True, True, True])


def test_running_median_drops_a_short_run_and_passes_a_steady_trend() -> None:
    values = np.linspace(0.0, 1.0, 20)
    valid = np.ones(20, bool)
    valid[[3, 4]] = False
    np.testing.assert_allclose(running_median(values, valid, 4), values)  # ends included: the window stays centred
    spiked = values.copy()
    spiked[[9, 10]] += 0.5
    spiked[[3, 4]] = np.nan  # not valid: skipped by the windows, kept as they are
    out = running_median(spiked, valid, 4)
    # Against the spike's 0.5: the two spiked values above the median shift it by two of the trend's steps at most.
    np.testing.assert_allclose(out[valid], values[valid], atol=2 * values[1] + 1e-9)
    assert np.isnan(out[[3, 4]]).all()
    np.testing.assert_array_equal(running_median(values, np.zeros(20, bool), 4), values)
