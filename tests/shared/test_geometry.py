"""Intrinsics that cannot be their image's pinhole are named with the reason, before anything uses them."""

import pytest

from shared.geometry import default_intrinsics, intrinsics_problem


@pytest.mark.parametrize(
    ("fx", "fy", "cx", "cy", "width", "height"),
    [
        (*default_intrinsics(832, 480).values(), 832, 480),
        (3000.0, 3000.0, 2016.0, 1512.0, 4032, 3024),  # a phone's main camera, 68 degrees across
        (47_000.0, 47_000.0, 416.0, 240.0, 832, 480),  # a 1.01 degree telephoto
        (600.0, 600.0, -800.0, 900.0, 832, 480),  # a crop far from the lens's centre
    ],
)
def test_a_cameras_intrinsics_pass(fx: float, fy: float, cx: float, cy: float, width: int, height: int) -> None:
    assert intrinsics_problem(fx, fy, cx, cy, width, height) is None


@pytest.mark.parametrize(
    ("intrinsics", "reason"),
    [
        ((4.2, 4.2, 416.0, 240.0), "fx 4.2 gives the 832x480 image a 179 degree field of view across its 832 pixels"),
        ((1e9, 1e9, 416.0, 240.0), "fx 1e+09 gives the 832x480 image a 4.77e-05 degree field of view"),
        ((600.0, 1.0, 416.0, 240.0), "fy 1 gives"),
        ((600.0, 600.0, -1e6, 240.0), "principal point (-1e+06, 240) is more than the image's size outside"),
        ((600.0, 600.0, 416.0, 961.0), "principal point (416, 961)"),
    ],
)
def test_impossible_intrinsics_are_named(intrinsics: tuple[float, float, float, float], reason: str) -> None:
    problem = intrinsics_problem(*intrinsics, 832, 480)
    assert problem is not None and reason in problem
