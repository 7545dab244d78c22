"""Step 1: calibration checks and the camera-to-robot mapping."""

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from services.executor.alignment import (
    ROTATION_TOLERANCE,
    align,
    candidate_calibrations,
    check_rotation,
)
from services.executor.errors import NotARotation
from services.executor.robots import PROFILES
from shared.errors import InvalidInput
from shared.schemas.common import Calibration
from tests.executor.fk_trajectories import trajectory_from_poses

seeds = st.integers(0, 2**31 - 1)


@settings(max_examples=30, deadline=None)
@given(seeds)
def test_accepts_rotations(seed: int) -> None:
    m = Rotation.random(random_state=seed).as_matrix()
    assert np.array_equal(check_rotation(m.tolist()), m)
    # A rotation typed with 4 decimals still passes.
    check_rotation(np.round(m, 4))


@settings(max_examples=30, deadline=None)
@given(seeds, st.sampled_from(["scale", "reflect", "shear", "swap"]))
def test_rejects_non_rotations_with_their_data(seed: int, kind: str) -> None:
    rng = np.random.default_rng(seed)
    m = Rotation.random(random_state=seed).as_matrix()
    if kind == "scale":
        m = m * rng.uniform(1.01, 3.0)
    elif kind == "reflect":
        m = m @ np.diag([1.0, 1.0, -1.0])
    elif kind == "shear":
        m = m @ np.array([[1.0, rng.uniform(0.01, 1.0), 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    else:
        m = m[[1, 0, 2]]  # a permutation with det -1
    with pytest.raises(NotARotation) as caught:
        check_rotation(m.tolist())
    error = caught.value
    assert isinstance(error, InvalidInput) and error.status == 422
    assert error.data["rotation"] == m.tolist()
    assert (
        error.data["orthonormality_error"] > ROTATION_TOLERANCE
        or abs(error.data["determinant"] - 1) > ROTATION_TOLERANCE
    )


def test_rejects_nan_matrix() -> None:
    with pytest.raises(NotARotation):
        check_rotation([[1.0, 0.0, 0.0], [0.0, float("nan"), 0.0], [0.0, 0.0, 1.0]])


def test_maps_positions_and_rotations_and_applies_the_palm_to_ee_transform() -> None:
    rng = np.random.default_rng(1)
    poses = [pin.SE3(Rotation.random(random_state=i).as_matrix(), rng.uniform(-1, 1, 3)) for i in range(5)]
    trajectory = trajectory_from_poses(poses)
    m = Rotation.random(random_state=7).as_matrix()
    t = np.array([0.3, -0.2, 0.5])
    offset = PROFILES["franka_panda"].wrist_to_ee
    aligned = align(trajectory, Calibration(rotation=m.tolist(), translation=t.tolist()), offset)
    for pose, p, r, target in zip(poses, aligned.wrist_positions, aligned.wrist_rotations, aligned.targets):
        assert np.allclose(p, m @ pose.translation + t)
        assert np.allclose(r, m @ pose.rotation)
        assert np.allclose(target.homogeneous, (pin.SE3(m @ pose.rotation, p) * offset).homogeneous)
    assert aligned.times.tolist() == [f.t for f in trajectory.frames]


@pytest.mark.parametrize("robot", sorted(PROFILES))
def test_default_calibrations_centre_the_median_wrist_and_turn_about_the_vertical(robot: str) -> None:
    profile = PROFILES[robot]
    default = profile.default_calibration
    # An outlier frame (a depth jump) moves the mean but not the median.
    positions = [[0.1, 0.2, 0.6], [0.12, 0.2, 0.62], [0.1, 0.22, 0.6], [0.1, 0.2, 1.4], [0.08, 0.18, 0.58]]
    poses = [pin.SE3(Rotation.random(random_state=i).as_matrix(), np.array(p)) for i, p in enumerate(positions)]
    trajectory = trajectory_from_poses(poses)
    calibrations = candidate_calibrations(profile, trajectory, None)
    assert len(calibrations) == len(default.yaws) * len(default.shifts)
    level = np.array(default.rotation)
    assert np.allclose(calibrations[0].rotation, level)  # the level camera at the centre comes first
    for i, calibration in enumerate(calibrations):
        yaw, shift = default.yaws[i // len(default.shifts)], default.shifts[i % len(default.shifts)]
        m = np.array(calibration.rotation)
        assert np.allclose(m @ level.T, Rotation.from_euler("z", yaw).as_matrix())  # a turn about R's z only
        aligned = align(trajectory, calibration, profile.wrist_to_ee)
        assert np.allclose(np.median(aligned.wrist_positions, axis=0), np.add(default.centre, shift))
        # The motion keeps its shape: displacements are rotated, not scaled.
        assert np.allclose(np.diff(aligned.wrist_positions, axis=0), np.diff(positions, axis=0) @ m.T)
    given_calibration = Calibration(rotation=np.eye(3).tolist())
    assert candidate_calibrations(profile, trajectory, given_calibration) == [given_calibration]
