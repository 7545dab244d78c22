"""The CPU stub planner: determinism, outputs, multi-stage continuity, ground truth against its own pixels, and
detection by the real MediaPipe hand landmarker. Backgrounds are the bundled tabletop scene."""

import json
from pathlib import Path

import cv2
import mediapipe as mp
import numpy as np
import pytest
from mediapipe.tasks.python import vision
from mediapipe.tasks.python.core.base_options import BaseOptions
from scipy.spatial.transform import Rotation

from services.planner.backends.base import FPS, FRAMES_PER_STAGE, HEIGHT, WIDTH, StageInput, StageOutput
from services.planner.backends.stub.backend import StubBackend
from services.planner.backends.stub.motion import UP, MotionPlanner
from shared.errors import InvalidInput, JobCanceled
from shared.geometry import default_intrinsics, palm_frame, project
from shared.schemas.common import Intrinsics
from shared.schemas.stage import HandTruth
from shared.settings import get_settings
from shared.video import decode_frames, encode_mp4

IMAGE_PATH = Path(__file__).resolve().parents[2] / "examples" / "tabletop.png"
K = Intrinsics(**default_intrinsics(WIDTH, HEIGHT))
HISTORY = 5


@pytest.fixture(scope="module")
def image() -> np.ndarray:
    bgr = cv2.imread(str(IMAGE_PATH))
    assert bgr is not None and bgr.shape == (HEIGHT, WIDTH, 3)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def stage_input(
    image: np.ndarray,
    seed: int,
    stage: int = 1,
    history: np.ndarray | None = None,
    state: dict | None = None,
    intrinsics: Intrinsics = K,
) -> StageInput:
    return StageInput(
        stage=stage,
        num_stages=2,
        instruction="pick up the apple",
        image=image,
        history=history,
        seed=seed,
        steps=1,
        text_guidance=0.0,
        history_guidance=0.0,
        intrinsics=intrinsics,
        previous_state=state or {},
    )


def truth_of(out: StageOutput) -> HandTruth:
    return HandTruth.model_validate_json(out.artifacts["truth.json"])


def keypoints(truth: HandTruth) -> np.ndarray:
    return np.array([f.keypoints_cam for f in truth.frames])


def pixels(points: np.ndarray, k: Intrinsics = K) -> np.ndarray:
    return project(points, k.fx, k.fy, k.cx, k.cy)


@pytest.fixture(scope="module")
def first(image: np.ndarray) -> StageOutput:
    return StubBackend().generate(stage_input(image, seed=7), lambda fraction: None)


@pytest.fixture(scope="module")
def second(image: np.ndarray, first: StageOutput) -> StageOutput:
    # The state travels as JSON in stage.json; the history as the previous stage's last frames.
    state = json.loads(json.dumps(first.state))
    return StubBackend().generate(stage_input(image, 7, 2, first.frames[-HISTORY:].copy(), state), lambda f: None)


def test_same_seed_gives_identical_output(image: np.ndarray, first: StageOutput) -> None:
    again = StubBackend().generate(stage_input(image, seed=7), lambda fraction: None)
    assert np.array_equal(again.frames, first.frames)
    assert again.artifacts == first.artifacts
    assert again.state == first.state


def test_another_seed_moves_differently(image: np.ndarray, first: StageOutput) -> None:
    other = truth_of(StubBackend().generate(stage_input(image, seed=8), lambda fraction: None))
    distance = np.linalg.norm(keypoints(other) - keypoints(truth_of(first)), axis=2)
    assert np.median(distance) > 0.02


def test_outputs_have_the_planner_shapes_and_the_truth_is_consistent(first: StageOutput) -> None:
    assert first.frames.shape == (FRAMES_PER_STAGE, HEIGHT, WIDTH, 3) and first.frames.dtype == np.uint8
    json.dumps(first.state)
    truth = truth_of(first)
    assert (truth.stage, truth.fps, truth.width, truth.height, truth.hand) == (1, FPS, WIDTH, HEIGHT, "right")
    assert truth.intrinsics == K and truth.depth_png == "depth.png" and truth.motion.startswith("reach-grasp-lift/")
    assert [f.index for f in truth.frames] == list(range(FRAMES_PER_STAGE))
    points = keypoints(truth)
    assert np.allclose([f.wrist_position for f in truth.frames], points[:, 0])
    quats = np.array([f.wrist_quaternion_wxyz for f in truth.frames])
    for q, kp in zip(quats, points):
        assert np.allclose(Rotation.from_quat(q, scalar_first=True).as_matrix(), palm_frame(kp), atol=1e-9)
    assert np.all(np.einsum("ti,ti->t", quats[1:], quats[:-1]) > 0), "quaternion signs must be continuous"
    # An adult hand at arm's length, fully in the image.
    assert 0.085 < np.linalg.norm(points[0, 9] - points[0, 0]) < 0.10
    assert 0.075 < np.linalg.norm(np.diff(points[0, 9:13], axis=0), axis=1).sum() < 0.09
    assert points[:, 0, 2].min() > 0.35 and points[:, 0, 2].max() < 0.9
    uv = pixels(points.reshape(-1, 3))
    assert uv.min() >= 0 and uv[:, 0].max() < WIDTH and uv[:, 1].max() < HEIGHT


def test_the_hand_closes_on_the_object_and_lifts_it(first: StageOutput) -> None:
    truth = truth_of(first)
    aperture = np.array([f.aperture for f in truth.frames])
    closure = np.array([f.closure for f in truth.frames])
    [closed] = truth.grasp_close_frames
    assert truth.grasp_open_frames == []
    assert 0.08 <= aperture[0] <= 0.10 and 0.01 <= aperture[closed] <= 0.03
    assert closure[closed] == 1.0 and closure[closed - 1] < 1.0 and np.all(closure[closed:] == 1.0)
    assert np.all(np.diff(aperture[: closed + 1]) <= 1e-9), "the aperture only narrows until the grasp"
    wrist = keypoints(truth)[:, 0]
    assert np.dot(wrist[-1] - wrist[closed], UP) > 0.01, "the object is lifted after the grasp"


def test_stage_two_starts_where_stage_one_ended(first: StageOutput, second: StageOutput) -> None:
    assert np.array_equal(second.frames[:HISTORY], first.frames[-HISTORY:])
    before, after = truth_of(first), truth_of(second)
    assert np.allclose(keypoints(after)[:HISTORY], keypoints(before)[-HISTORY:], atol=1e-9)
    assert np.allclose(
        [f.wrist_quaternion_wxyz for f in after.frames[:HISTORY]],
        [f.wrist_quaternion_wxyz for f in before.frames[-HISTORY:]],
        atol=1e-9,
    )
    steps = np.linalg.norm(np.diff(keypoints(after), axis=0), axis=2).max(axis=1)
    assert steps[HISTORY - 1] < 0.005 and steps.max() < 0.03, "the motion goes on smoothly from the history"
    # The hand held the object at the end of stage 1: stage 2 sets it down and lets go, after the history.
    assert after.motion == "place-release-retreat" and after.grasp_close_frames == []
    [release] = after.grasp_open_frames
    closure = np.array([f.closure for f in after.frames])
    assert release >= HISTORY and closure[release - 1] == 1.0 and closure[release] < 1.0 and closure[-1] == 0.0


def test_truth_keypoints_land_on_drawn_skin(image: np.ndarray, first: StageOutput, second: StageOutput) -> None:
    for out in (first, second):
        uv = np.rint(pixels(keypoints(truth_of(out)).reshape(-1, 3))).astype(int)
        frame_of = np.repeat(np.arange(FRAMES_PER_STAGE), 21)
        colour = out.frames[frame_of, uv[:, 1], uv[:, 0]].astype(int)
        drawn = np.abs(colour - image[uv[:, 1], uv[:, 0]]).sum(axis=1) > 12
        skin_like = (colour[:, 0] > colour[:, 1]) & (colour[:, 1] > colour[:, 2]) & (colour[:, 0] - colour[:, 2] > 15)
        assert np.mean(drawn & skin_like) > 0.98


def test_depth_map_covers_the_drawn_hand_at_the_truth_depth(
    image: np.ndarray, first: StageOutput, second: StageOutput
) -> None:
    for out in (first, second):
        depth = cv2.imdecode(np.frombuffer(out.artifacts["depth.png"], np.uint8), cv2.IMREAD_UNCHANGED)
        assert depth.dtype == np.uint16 and depth.shape == (HEIGHT, WIDTH)
        has_depth = depth > 0
        drawn = np.abs(out.frames[0].astype(int) - image).sum(axis=2) > 12
        assert (has_depth & drawn).sum() / (has_depth | drawn).sum() > 0.9
        points = keypoints(truth_of(out))[0]
        uv = np.rint(pixels(points)).astype(int)
        error = np.abs(depth[uv[:, 1], uv[:, 0]] / 1000.0 - points[:, 2])
        # Keypoints are joint centres, about a finger's radius behind the surface; a few hide behind the hand.
        assert np.median(error) < 0.015 and np.mean(error < 0.04) > 0.85


def test_progress_is_reported_per_frame_and_cancel_propagates(image: np.ndarray) -> None:
    seen: list[float] = []
    StubBackend().generate(stage_input(image, seed=3), seen.append)
    assert len(seen) == FRAMES_PER_STAGE and seen[-1] == 1.0 and seen == sorted(seen)

    def cancel(fraction: float) -> None:
        if fraction > 0.5:
            raise JobCanceled("canceled")

    with pytest.raises(JobCanceled):
        StubBackend().generate(stage_input(image, seed=3), cancel)


def test_bad_inputs_are_refused(image: np.ndarray, first: StageOutput) -> None:
    backend = StubBackend()
    with pytest.raises(InvalidInput):
        backend.generate(stage_input(image[:, :640], seed=1), lambda f: None)
    with pytest.raises(InvalidInput):
        backend.generate(stage_input(image, 1, 2, first.frames[-1:]), lambda f: None)
    with pytest.raises(InvalidInput):
        backend.generate(stage_input(image, 1, 2, first.frames[-1:], {"holding": "yes"}), lambda f: None)
    with pytest.raises(InvalidInput):
        backend.generate(
            stage_input(image, 1, 2, np.repeat(first.frames[-1:], 25, axis=0), first.state), lambda f: None
        )


def test_seeds_draw_several_motions_that_stay_in_view() -> None:
    planner = MotionPlanner(K, WIDTH, HEIGHT)
    names = set()
    for seed in range(24):
        motion = planner.plan(np.random.default_rng([seed, 1]), 0, None, False, 0.0)
        assert planner.fits(motion.track)
        names.add(motion.name)
    assert len(names) >= 3


def test_another_camera_keeps_the_hand_in_its_image(image: np.ndarray) -> None:
    narrow = Intrinsics(fx=1000.0, fy=1000.0, cx=400.0, cy=250.0)
    truth = truth_of(StubBackend().generate(stage_input(image, 2, intrinsics=narrow), lambda f: None))
    assert truth.intrinsics == narrow
    uv = pixels(keypoints(truth).reshape(-1, 3), narrow)
    assert uv.min() >= 0 and uv[:, 0].max() < WIDTH and uv[:, 1].max() < HEIGHT


def _detect(frames: np.ndarray) -> tuple[list[np.ndarray | None], list[str]]:
    """MediaPipe Tasks HandLandmarker (VIDEO mode, as the extractor runs it): keypoints (21, 2) px or None."""
    options = vision.HandLandmarkerOptions(
        base_options=BaseOptions(model_asset_path=str(get_settings().hand_model)),
        running_mode=vision.RunningMode.VIDEO,
        num_hands=1,
    )
    landmarker = vision.HandLandmarker.create_from_options(options)
    found: list[np.ndarray | None] = []
    labels: list[str] = []
    try:
        for i, frame in enumerate(frames):
            result = landmarker.detect_for_video(
                mp.Image(image_format=mp.ImageFormat.SRGB, data=np.ascontiguousarray(frame)), int(i * 1000 / FPS)
            )
            if result.hand_landmarks:
                found.append(np.array([[p.x * WIDTH, p.y * HEIGHT] for p in result.hand_landmarks[0]]))
                labels.append(result.handedness[0][0].category_name)
            else:
                found.append(None)
    finally:
        landmarker.close()
    return found, labels


def test_mediapipe_finds_the_hand_where_the_truth_says(image: np.ndarray) -> None:
    if not get_settings().hand_model.is_file():
        pytest.fail(f"no hand landmarker bundle at {get_settings().hand_model}: run `make setup`")
    detected, frames, errors, labels = 0, 0, [], []
    for seed in range(20):
        out = StubBackend().generate(stage_input(image, seed), lambda fraction: None)
        found, seen = _detect(out.frames)
        labels += seen
        for kp, f in zip(found, truth_of(out).frames):
            frames += 1
            if kp is not None:
                detected += 1
                errors.append(np.linalg.norm(kp - pixels(np.array(f.keypoints_cam)), axis=1))
    assert detected / frames >= 0.95, f"MediaPipe found the hand in {detected}/{frames} frames"
    assert np.median(np.concatenate(errors)) < 6.0, "MediaPipe's keypoints should sit on the truth's joints"
    assert labels.count("Right") > 0.9 * len(labels), "MediaPipe should see a right hand"


def test_mediapipe_finds_the_hand_after_h264(image: np.ndarray) -> None:
    out = StubBackend().generate(stage_input(image, seed=11), lambda fraction: None)
    decoded = decode_frames(encode_mp4(out.frames, FPS))
    assert decoded.shape == out.frames.shape
    found, _ = _detect(decoded)
    assert sum(kp is not None for kp in found) >= 0.95 * FRAMES_PER_STAGE
