"""Videos the extractor does not track as they are coded, against the same stub stage's own extraction: one whose
frames would not fit its frame budget is tracked at a reduced size (the stage scaled up twice, an extractor whose
budget holds only the original's frames), one with a display rotation upright as a player shows it (the stage coded
turned, as a phone records portrait video). Each trajectory is in the video's pixels as displayed, and in meters."""

import cv2
import numpy as np

from services.extractor.pipeline import Extractor, ExtractorConfig
from shared.schemas.common import Intrinsics
from shared.schemas.trajectory import HandTrajectory
from shared.settings import get_settings
from shared.video import decode_frames, encode_mp4
from tests.extractor.stub_stages import StubStage, make_stages


def assert_same_trajectory(doc: HandTrajectory, original: HandTrajectory, scale: float) -> None:
    """`doc` follows the `original` trajectory, its keypoints in pixels `scale` times as large: within 4 px at the
    median and its wrist within 3 cm. A frame MediaPipe reads from slightly different pixels (an enlargement,
    H.264 again, a reduction) is read a little differently, and the fit can then take the other tilt in a stretch
    of frames: on a Zen 5 the reduced stage's keypoints came out 1.7 px (of the doubled frame) from the original's,
    its wrist 6 mm at the median, and 15 mm in one run of the whole suite. A mistake in the mapping between the two
    sizes (pixels or intrinsics) moves the wrist by tens of centimetres."""
    assert (doc.width, doc.height) == (round(scale * original.width), round(scale * original.height))
    both = [i for i, (a, b) in enumerate(zip(original.frames, doc.frames)) if a.keypoints_uv and b.keypoints_uv]
    assert len(both) >= 0.9 * len(original.frames)
    uv = np.array([original.frames[i].keypoints_uv for i in both])
    offsets = np.linalg.norm(np.array([doc.frames[i].keypoints_uv for i in both]) - scale * uv, axis=-1)
    wrist = np.array([f.wrist.position for f in original.frames])
    moved = np.linalg.norm(np.array([f.wrist.position for f in doc.frames]) - wrist, axis=1)
    assert np.median(offsets) < 4.0
    assert np.median(moved) < 0.03


def stage() -> StubStage:
    return make_stages(3, with_release=False)[0]


def test_a_video_tracked_at_a_reduced_size_reports_in_its_own_pixels(extractor: Extractor) -> None:
    stub = stage()
    frames = decode_frames(stub.video)
    height, width = frames.shape[1:3]
    doubled = np.stack([cv2.resize(f, (2 * width, 2 * height), interpolation=cv2.INTER_CUBIC) for f in frames])
    k = stub.truth.intrinsics
    # Pixel centres at integers: a pixel's centre u lands at 2u + 0.5 in the doubled frame.
    k2 = Intrinsics(fx=2 * k.fx, fy=2 * k.fy, cx=2 * k.cx + 0.5, cy=2 * k.cy + 0.5)
    small = Extractor(get_settings().hand_model, ExtractorConfig(frame_budget_bytes=frames.nbytes))
    try:
        reduced = small.extract(encode_mp4(doubled, stub.truth.fps), k2, "request")
    finally:
        small.close()
    assert_same_trajectory(reduced, extractor.extract(stub.video, k, "request"), 2.0)


def test_a_video_with_a_display_rotation_is_tracked_upright(extractor: Extractor) -> None:
    stub = stage()
    turned = np.ascontiguousarray(np.rot90(decode_frames(stub.video), -1, axes=(1, 2)))
    video = encode_mp4(turned, stub.truth.fps, quarter_turns=1)
    k = stub.truth.intrinsics
    assert_same_trajectory(extractor.extract(video, k, "request"), extractor.extract(stub.video, k, "request"), 1.0)
