"""The extractor against the truth of both test hands: issue 10's bounds on a small subset (conftest).

Every stage is observed once (conftest) and reconstructed with its true intrinsics, with and without the first
frame's depth. Frame shares are over the frames where the hand is fully in view; errors are pooled over every
frame of every stage of one hand (and size), then the median is taken. bench/bench_extractor.py prints the same
figures over 20 videos per hand. A bound the extractor does not reach yet is an expected failure (strict: the
test turns red once it is reached, so that the mark goes) whose reason is the figure the subset reached, never a
looser bound. A bound the subset's figure crosses between CPUs is a non-strict expected failure: MediaPipe's
landmarks differ a little from one CPU to another (its XNNPACK kernels follow the instruction set), so the subset's
figure falls on either side of such a bound from one machine to the next; its reason names the figures seen. The
videos themselves are the same bytes on every machine (shared.video.ENCODER_THREADS).
"""

import pytest

from services.extractor.evaluation import Figures, figures
from services.extractor.lifting import decode_depth_png
from services.extractor.pipeline import Extractor
from tests.extractor.conftest import TrackedStage

HANDS = ["stub", "p50"]
SIZES = ["p5", "p95"]


def cases(names: list[str], not_yet: dict[str, str], either_side: dict[str, str] | None = None) -> list:
    """Parameters `names`: those in `not_yet` strict expected failures, those in `either_side` non-strict ones, each
    with the figures the subset reached (on the Zen 3, the Xeon and the slower family-23 Zen of
    docs/extractor-accuracy.md, whose generation was not recorded) as its reason."""
    either_side = either_side or {}
    out = []
    for n in names:
        if n in not_yet:
            mark = pytest.mark.xfail(strict=True, reason=f"not reached yet: {not_yet[n]} on the subset")
            out.append(pytest.param(n, marks=mark))
        elif n in either_side:
            mark = pytest.mark.xfail(strict=False, reason=f"either side of the bound between CPUs: {either_side[n]}")
            out.append(pytest.param(n, marks=mark))
        else:
            out.append(n)
    return out


@pytest.fixture(scope="module")
def results(extractor: Extractor, tracked_stages: list[TrackedStage]) -> dict[str, Figures]:
    out = {}
    for hand in HANDS + SIZES:
        stages = [t for t in tracked_stages if t.hand == hand and t.observation is not None]
        docs, depth_docs = [], []
        for tracked in stages:
            truth, obs = tracked.stage.truth, tracked.observation
            assert obs is not None
            depth = decode_depth_png(tracked.stage.depth_png, (obs.height, obs.width))
            docs.append(extractor.reconstruct(obs, truth.intrinsics, "request"))
            depth_docs.append(extractor.reconstruct(obs, truth.intrinsics, "request", depth))
        failed = [t.stage.truth for t in tracked_stages if t.hand == hand and t.observation is None]
        out[hand] = figures([t.stage.truth for t in stages], docs, depth_docs, extractor.retargeter, failed)
    return out


def test_the_subset_covers_both_hands_and_several_motions(tracked_stages: list[TrackedStage]) -> None:
    assert {t.hand for t in tracked_stages} == set(HANDS + SIZES)
    assert len({t.stage.truth.motion for t in tracked_stages if t.hand == "stub"}) >= 4


@pytest.mark.parametrize("hand", HANDS)
def test_hand_detected_in_95_and_measured_in_90_percent_of_the_frames_in_view(
    results: dict[str, Figures], hand: str
) -> None:
    assert results[hand].detected >= 0.95 and results[hand].measured >= 0.90, results[hand]


@pytest.mark.parametrize("hand", HANDS)
def test_true_intrinsics_wrist_rotation_within_15_degrees(results: dict[str, Figures], hand: str) -> None:
    assert results[hand].rotation_deg <= 15.0


@pytest.mark.parametrize(
    "hand",
    cases(
        HANDS,
        {"p50": "5.4-6.4 cm"},
        {
            "stub": "2.5-2.6 cm on a Zen 3, 2.75 cm on a slower family-23 Zen; 2.4-2.5 cm on a Xeon before the "
            "encoder's threads were fixed"
        },
    ),
)
def test_true_intrinsics_position_within_2_5_cm(results: dict[str, Figures], hand: str) -> None:
    assert results[hand].position_m <= 0.025


@pytest.mark.parametrize(
    "hand", cases(HANDS, {"stub": "1.7-1.8 cm (2.2-2.6 before the still start)", "p50": "3.1-4.0 cm"})
)
def test_true_intrinsics_displacement_within_1_5_cm(results: dict[str, Figures], hand: str) -> None:
    assert results[hand].displacement_m <= 0.015


@pytest.mark.parametrize(
    "size",
    cases(
        SIZES,
        {"p5": "4.1-4.8 cm"},
        {
            "p95": "3.1-3.9 cm on the subset's two videos on a Zen 3, 2.8 cm on a slower family-23 Zen, 1.8-2.4 cm "
            "on a Xeon (benchmark's six: 2.8-3.8)"
        },
    ),
)
def test_other_hand_sizes_displacement_within_2_cm(results: dict[str, Figures], size: str) -> None:
    assert results[size].displacement_m <= 0.02


@pytest.mark.parametrize(
    "hand", cases(HANDS + SIZES, {"stub": "1.7-2.2 cm", "p50": "2.3-3.7 cm", "p5": "1.7-2.1 cm", "p95": "2.5-3.9 cm"})
)
def test_first_frame_depth_position_within_1_5_cm(results: dict[str, Figures], hand: str) -> None:
    assert results[hand].depth_position_m is not None and results[hand].depth_position_m <= 0.015


@pytest.mark.parametrize("hand", HANDS)
def test_grasp_events_within_2_frames_of_the_truth(results: dict[str, Figures], hand: str) -> None:
    offsets = results[hand].event_offsets
    assert len(offsets) >= 4
    assert all(offset is not None and abs(offset) <= 2 for offset in offsets), offsets
    assert results[hand].extra_events == 0


@pytest.mark.parametrize("hand", cases(HANDS, {}, {"p50": "14.1-15.4 deg on the subset between runs and CPUs"}))
def test_robot_fingertip_directions_within_15_degrees_of_the_human(results: dict[str, Figures], hand: str) -> None:
    assert results[hand].fingertip_deg <= 15.0
