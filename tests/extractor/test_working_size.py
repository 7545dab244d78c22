"""A video whose frames would not fit the extractor's frame budget is tracked at a reduced size, and its trajectory is
still in the video's own pixels and meters: a stub stage scaled up twice, extracted by an extractor whose budget
holds only the original's frames, against the original video's extraction."""

import cv2
import numpy as np

from services.extractor.pipeline import Extractor, ExtractorConfig
from shared.schemas.common import Intrinsics
from shared.settings import get_settings
from shared.video import decode_frames, encode_mp4
from tests.extractor.stub_stages import make_stages


def test_a_video_tracked_at_a_reduced_size_reports_in_its_own_pixels(extractor: Extractor) -> None:
    stage = make_stages(3, with_release=False)[0]
    frames = decode_frames(stage.video)
    height, width = frames.shape[1:3]
    doubled = np.stack([cv2.resize(f, (2 * width, 2 * height), interpolation=cv2.INTER_CUBIC) for f in frames])
    k = stage.truth.intrinsics
    # Pixel centres at integers: a pixel's centre u lands at 2u + 0.5 in the doubled frame.
    k2 = Intrinsics(fx=2 * k.fx, fy=2 * k.fy, cx=2 * k.cx + 0.5, cy=2 * k.cy + 0.5)
    small = Extractor(get_settings().hand_model, ExtractorConfig(frame_budget_bytes=frames.nbytes))
    try:
        reduced = small.extract(encode_mp4(doubled, stage.truth.fps), k2, "request")
    finally:
        small.close()
    original = extractor.extract(stage.video, k, "request")

    assert (reduced.width, reduced.height) == (2 * width, 2 * height)
    both = [i for i, (a, b) in enumerate(zip(original.frames, reduced.frames)) if a.keypoints_uv and b.keypoints_uv]
    assert len(both) >= 0.9 * len(frames)
    uv = np.array([original.frames[i].keypoints_uv for i in both])
    uv_reduced = np.array([reduced.frames[i].keypoints_uv for i in both])
    offsets = np.linalg.norm(uv_reduced - 2 * uv, axis=-1)
    wrist = np.array([f.wrist.position for f in original.frames])
    wrist_reduced = np.array([f.wrist.position for f in reduced.frames])
    # The reduced frames are the original's through a cubic enlargement, H.264 and an area reduction, so MediaPipe
    # reads them a little differently: 1.7 px (of the doubled frame) and 6 mm apart at the median on a Zen 5.
    assert np.median(offsets) < 4.0
    assert np.median(np.linalg.norm(wrist_reduced - wrist, axis=1)) < 0.015
