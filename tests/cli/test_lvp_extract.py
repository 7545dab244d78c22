"""`lvp extract` as a user runs it: a real process on a stub plan's H.264 video, with and without intrinsics and
depth; issue 10's hard videos (a blank background, a hand labelled as the other side, a hand that leaves the frame)
succeed; a video without a hand and a file that is no video end with their exit status and a clear message."""

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from shared.schemas.trajectory import HandTrajectory
from shared.video import encode_mp4
from tests.extractor.hard_videos import INTRINSICS, HardVideo, hard_videos
from tests.extractor.stub_stages import make_stages


def lvp_extract(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cli.main", "extract", *args], capture_output=True, text=True, timeout=180
    )


@pytest.fixture(scope="module")
def stage_files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, str]:
    stage = make_stages(0, with_release=False)[0]
    folder = tmp_path_factory.mktemp("stage")
    (folder / "video.mp4").write_bytes(stage.video)
    (folder / "depth.png").write_bytes(stage.depth_png)
    k = stage.truth.intrinsics
    return folder / "video.mp4", folder / "depth.png", f"{k.fx},{k.fy},{k.cx},{k.cy}"


def test_writes_the_trajectory_with_intrinsics_and_depth(stage_files: tuple[Path, Path, str], tmp_path: Path) -> None:
    video, depth, intrinsics = stage_files
    out = tmp_path / "nested" / "trajectory.json"
    result = lvp_extract(str(video), "--intrinsics", intrinsics, "--depth", str(depth), "-o", str(out))
    assert result.returncode == 0, result.stderr
    doc = HandTrajectory.model_validate_json(out.read_text())
    assert (doc.frame_count, doc.width, doc.height, doc.hand) == (49, 832, 480, "right")
    assert doc.intrinsics_source == "request" and doc.depth_used
    assert "49 frames" in result.stderr
    assert doc.camera_motion is not None
    assert f"camera motion {doc.camera_motion.score:.2f} px of flow (threshold 1.00)" in result.stderr


def test_a_depth_map_in_centimetres_is_not_used_and_says_why(
    stage_files: tuple[Path, Path, str], tmp_path: Path
) -> None:
    video, depth, intrinsics = stage_files
    millimetres = cv2.imread(str(depth), cv2.IMREAD_UNCHANGED)
    centimetres = tmp_path / "depth_cm.png"
    cv2.imwrite(str(centimetres), (millimetres // 10).astype(np.uint16))
    out = tmp_path / "trajectory.json"
    result = lvp_extract(str(video), "--intrinsics", intrinsics, "--depth", str(centimetres), "-o", str(out))
    assert result.returncode == 0, result.stderr
    doc = HandTrajectory.model_validate_json(out.read_text())
    assert not doc.depth_used and doc.quality is not None and doc.quality.depth_unused is not None
    assert "lvp extract: the depth map was not used: it puts the first frame's hand at 0.1" in result.stderr
    assert "is it in millimetres" in result.stderr


def test_default_intrinsics_to_standard_output(stage_files: tuple[Path, Path, str]) -> None:
    result = lvp_extract(str(stage_files[0]))
    assert result.returncode == 0, result.stderr
    doc = HandTrajectory.model_validate_json(result.stdout)
    assert doc.intrinsics_source == "default" and not doc.depth_used


@pytest.mark.parametrize("video", hard_videos(), ids=lambda v: v.name)
def test_a_hard_video_is_extracted(video: HardVideo, tmp_path: Path) -> None:
    path, out = tmp_path / "video.mp4", tmp_path / "trajectory.json"
    path.write_bytes(video.video)
    k = ",".join(str(INTRINSICS[name]) for name in ("fx", "fy", "cx", "cy"))
    result = lvp_extract(str(path), "--intrinsics", k, "--hand", "right", "-o", str(out))
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr
    doc = HandTrajectory.model_validate_json(out.read_text())
    assert doc.quality is not None and doc.quality.measured_fraction >= 0.9 * (1 - len(video.away) / doc.frame_count)
    assert not any(f.measured for f in doc.frames if f.index in video.away)
    assert "measured" in result.stderr
    # Only the mirrored video, a left hand asked for as the right one, is said to look like the other hand.
    assert ("if the video shows a left hand, run again with --hand left" in result.stderr) == (video.name == "mirrored")


def test_a_video_without_a_hand_exits_1(tmp_path: Path) -> None:
    video = tmp_path / "empty.mp4"
    frames = np.full((8, 480, 832, 3), 128, dtype=np.uint8)
    video.write_bytes(encode_mp4(frames, 16.0))
    result = lvp_extract(str(video), "-o", str(tmp_path / "t.json"))
    assert result.returncode == 1 and "no right hand was found" in result.stderr
    assert "Traceback" not in result.stderr and not (tmp_path / "t.json").exists()


@pytest.mark.parametrize("args", [["--intrinsics", "1,2,3"], ["--intrinsics", "nan,1,2,3"]])
def test_invalid_input_exits_2(stage_files: tuple[Path, Path, str], args: list[str]) -> None:
    result = lvp_extract(str(stage_files[0]), *args)
    assert result.returncode == 2 and "--intrinsics" in result.stderr and "Traceback" not in result.stderr


def test_intrinsics_in_millimetres_exit_2(stage_files: tuple[Path, Path, str]) -> None:
    result = lvp_extract(str(stage_files[0]), "--intrinsics", "4.2,4.2,416,240")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "intrinsics: fx 4.2 gives the 832x480 image a 179 degree field of view" in result.stderr


def test_a_file_that_is_no_video_exits_2(tmp_path: Path) -> None:
    text = tmp_path / "notes.mp4"
    text.write_text("not a video")
    result = lvp_extract(str(text))
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert result.stderr.strip().endswith("not a readable video (Invalid data found when processing input)")
