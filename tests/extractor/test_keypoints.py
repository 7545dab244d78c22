"""MediaPipe's mirrored reads: found by continuity, whatever the label's level, and kept out of the aperture. Frames
the palm detector misses: found by tracking the hand backward from where it was found."""

import numpy as np
import pytest

from services.extractor.evaluation import trajectory_errors
from services.extractor.keypoints import MIRROR_SWAP, PRIME_FRAMES, HandTrack, mirrored_frames
from services.extractor.pipeline import TRACKING_SHARE, Extractor, _aperture_frames, _image_aperture_ratio
from services.extractor.retarget_gripper import grasp_events
from shared.errors import JobCanceled
from shared.geometry import INDEX_TIP, THUMB_TIP, project
from shared.video import decode_frames
from tests.extractor.stub_stages import make_stages
from tests.extractor.test_lifting import FPS, model_hand, track_of

FRAMES = 49


def mirrored_read(uv: np.ndarray) -> np.ndarray:
    """The mirrored read of keypoints (21, 2), as MediaPipe's were on the stub's pinches: the same four fingers
    labelled the other way round (its index on the little finger), the thumb reflected to beyond the little
    finger across the line from the wrist through the knuckles' midpoint."""
    out = uv[MIRROR_SWAP].copy()
    axis = (uv[5] + uv[17]) / 2 - uv[0]
    axis /= np.linalg.norm(axis)
    arm = uv[1:5] - uv[0]
    out[1:5] = uv[0] + 2.0 * (arm @ axis)[:, None] * axis - arm
    return out


def still_hand(scores: float | np.ndarray = 0.9) -> HandTrack:
    track = track_of(np.repeat(model_hand(1), FRAMES, axis=0))
    return HandTrack(track.uv, track.world, np.broadcast_to(scores, FRAMES).copy(), track.detected, 0.0)


def mirror(track: HandTrack, frames: slice, score: float) -> None:
    for t in range(FRAMES)[frames]:
        track.uv[t] = mirrored_read(track.uv[t])
    track.confidence[frames] = score


def test_a_mirrored_stretch_is_found_by_continuity() -> None:
    track = still_hand()
    mirror(track, slice(20, 31), 0.2)
    expected = np.zeros(FRAMES, bool)
    expected[20:31] = True
    np.testing.assert_array_equal(mirrored_frames(track), expected)


def test_a_video_that_starts_mirrored_keeps_the_read_the_labels_favour() -> None:
    track = still_hand()
    mirror(track, slice(0, 8), 0.3)
    assert mirrored_frames(track).tolist() == [True] * 8 + [False] * (FRAMES - 8)


def test_a_video_labelled_the_other_side_throughout_keeps_the_longer_read() -> None:
    """MediaPipe named the whole video's hand the other side (scores 0.1): the label cannot tell the two reads
    apart, the frames can."""
    track = still_hand(0.1)
    mirror(track, slice(30, 40), 0.1)
    assert np.flatnonzero(mirrored_frames(track)).tolist() == list(range(30, 40))


def test_a_label_that_changes_without_a_mirror_image_flags_nothing() -> None:
    """The mesh hand's labels read 0.2-0.5 while it was open and 0.97 closed, with no mirrored read at all: a rule
    on the label's level took the open hand for mirrored."""
    track = still_hand(np.r_[np.full(25, 0.3), np.full(FRAMES - 25, 0.97)])
    assert not mirrored_frames(track).any()


def test_lost_frames_between_two_reads_of_the_same_side_are_no_flip() -> None:
    track = still_hand()
    track.uv[10:20], track.detected[10:20], track.confidence[10:20] = np.nan, False, 0.0
    assert not mirrored_frames(track).any()


def test_a_hold_read_mirrored_stays_closed() -> None:
    """The hand closes its thumb onto its index at frames 20-24 and holds; MediaPipe reads frames 27-40 as the
    mirror image of an open hand, as it did on a stub pinch seen from the side (there the close event came 14
    frames late). The aperture over the mirrored read is filled in from the frames beside it."""
    open_hand = still_hand()
    track = still_hand()
    for t in range(20, FRAMES):
        share = min((t - 19) / 5.0, 1.0)
        tip = track.uv[t, INDEX_TIP] + 0.2 * (track.uv[t, THUMB_TIP] - track.uv[t, INDEX_TIP])
        track.uv[t, THUMB_TIP] = track.uv[t, THUMB_TIP] + share * (tip - track.uv[t, THUMB_TIP])
    for t in range(27, 41):
        track.uv[t] = mirrored_read(open_hand.uv[t])
    track.confidence[27:41] = 0.2
    seen = _aperture_frames(track.detected, mirrored_frames(track))
    ratio = _image_aperture_ratio(track, seen)
    closed, events = grasp_events(ratio, np.zeros(FRAMES), FPS, seen)
    assert [kind for _, kind in events] == ["close"] and abs(events[0][0] - 24) <= 2, events
    assert closed[25:].all()
    # As labelled, the mirrored frames read open.
    assert _image_aperture_ratio(track, track.detected)[27:41].min() > 2 * ratio[27:41].max()


def test_the_stub_pinch_mediapipe_reads_mirrored_closes_on_time(extractor: Extractor) -> None:
    """Stub seed 15: on the slower family-23 Zen and on the Zen 3 CPUs MediaPipe reads 13 frames of the held pinch as
    the mirror image, its aperture there 0.8 of the open hand's, and the close event came 14 frames late."""
    stage = make_stages(15, with_release=False)[0]
    errors = trajectory_errors(extractor.extract(stage.video, stage.truth.intrinsics), stage.truth)
    assert errors.extra_events == 0 and all(o is not None and abs(o) <= 2 for o in errors.event_frames), errors


def test_frames_the_palm_detector_misses_are_found_by_tracking_back(extractor: Extractor) -> None:
    """Sensor noise fading out over a video's first 12 frames (an exposure settling): the palm detector finds the
    hand only from frame 8 on, and the landmarker, tracking it backward from there, reads it in every frame before,
    within a few pixels of the truth (3-6 px median)."""
    stage = make_stages(0, with_release=False)[0]
    frames = decode_frames(stage.video).astype(float)
    noise = np.random.default_rng(0).normal(0.0, 1.0, frames[0].shape)
    for t in range(12):
        frames[t] += 80.0 * (1.0 - t / 12) * np.roll(noise, 97 * t)
    track = extractor.detector.track(frames.clip(0, 255).astype(np.uint8), stage.truth.fps, "right")
    k = stage.truth.intrinsics
    for frame in stage.truth.frames[:12]:
        truth = project(np.array(frame.keypoints_cam), k.fx, k.fy, k.cx, k.cy)
        assert track.detected[frame.index], frame.index
        assert np.median(np.linalg.norm(track.uv[frame.index] - truth, axis=1)) < 8.0, frame.index


def test_tracking_back_calls_the_landmarker_at_most_once_more_per_frame(extractor: Extractor) -> None:
    """A hand found and lost every other frame (every odd frame blank) starts a backward pass at every frame: each
    would cost a priming, and together they stop at one more landmarker call per frame of the video."""
    stage = make_stages(0, with_release=False)[0]
    frames = decode_frames(stage.video)
    frames[1::2] = 128
    detector = extractor.detector
    landmarker = detector._landmarker(1)
    calls = 0
    detect = landmarker.detect_for_video

    def counted(*args: object) -> object:
        nonlocal calls
        calls += 1
        return detect(*args)

    landmarker.detect_for_video = counted  # type: ignore[method-assign]
    try:
        track = detector.track(frames, stage.truth.fps, "right")
    finally:
        del landmarker.detect_for_video
    forward = 1 + PRIME_FRAMES + len(frames)
    assert forward < calls <= forward + len(frames)
    assert not track.detected[1::2].any() and track.detected[::2].mean() > 0.9


def test_the_backward_passes_hold_the_progress_and_a_cancel_stops_them(extractor: Extractor) -> None:
    """The backward passes read frames after the forward pass's last: the progress reported holds there (never
    back), and a cancel raised from the callback during them stops the extraction."""
    stage = make_stages(0, with_release=False)[0]
    frames = decode_frames(stage.video)
    frames[1::2] = 128  # a backward pass from every even frame
    reported: list[float] = []
    extractor.observe(frames, stage.truth.fps, "right", reported.append)
    assert len(reported) > len(frames) and reported == sorted(reported)
    assert reported[len(frames) - 1] == reported[-1] == pytest.approx(TRACKING_SHARE)

    def cancel_after_the_forward_pass(fraction: float) -> None:
        if len(reported) == len(frames):
            raise JobCanceled("canceled")
        reported.append(fraction)

    reported.clear()
    with pytest.raises(JobCanceled):
        extractor.observe(frames, stage.truth.fps, "right", cancel_after_the_forward_pass)


def test_a_video_canceled_midway_leaves_the_next_one_as_it_would_be(extractor: Extractor) -> None:
    """A worker keeps one landmarker, whose VIDEO mode wants every timestamp later than the last it saw. A cancel
    two seconds into a video used to leave the detector's clock behind the landmarker's, and the worker's next
    extraction failed with "Input timestamp must be monotonically increasing"."""
    stage = make_stages(0, with_release=False)[0]
    frames = decode_frames(stage.video)
    before = extractor.detector.track(frames, stage.truth.fps, "right")

    def cancel_at_frame_40(i: int) -> None:
        if i == 40:
            raise JobCanceled("canceled")

    with pytest.raises(JobCanceled):
        extractor.detector.track(frames, stage.truth.fps, "right", cancel_at_frame_40)
    after = extractor.detector.track(frames, stage.truth.fps, "right")
    assert np.array_equal(after.detected, before.detected) and np.array_equal(after.uv, before.uv)
