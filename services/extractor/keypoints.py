"""Hand keypoints per frame: MediaPipe Tasks HandLandmarker in VIDEO mode, one hand tracked.

MediaPipe gives, per detected hand, 21 landmarks in normalised image coordinates, the same 21 in meters around the
hand's centre ("world landmarks", MediaPipe's own hand-size prior) and a handedness label with its score.
In mediapipe 1.2.3 the label names the subject's hand in an un-mirrored image (a right hand is "Right"); this
was checked on the stub planner's rendered right hand. The label is a guess from appearance, and on hands it was
not trained on it is often wrong or unsure (scores of 0.5-0.7, whole videos labelled the other side), so it never
decides alone which detections are kept: the hand is followed by continuity (HandKeypointDetector.track).
Continuity also finds the frames whose landmarks are the hand's mirror image (mirrored_frames). Frames the palm
detector misses before a frame where it finds the hand again are read by tracking the hand backward from there
(HandKeypointDetector._track_back).
"""

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mediapipe as mp
import numpy as np
from mediapipe.tasks.python import vision
from mediapipe.tasks.python.core.base_options import BaseOptions

from shared.schemas.common import HandSide

NUM_KEYPOINTS = 21
LABELS: dict[str, HandSide] = {"Right": "right", "Left": "left"}
MIN_SCORE = 0.2
"""MediaPipe's palm detection, hand presence and tracking thresholds (its default is 0.5 for each). Closed hands
seen from the back score low on presence although their landmarks stay good; the lower threshold keeps them."""
PRIME_FRAMES = 4
"""Times the first frame is shown to the landmarker before it is measured (see HandKeypointDetector._prime)."""
RESET_GAP_MS = 1000
"""Timestamp gap between videos fed to one landmarker (VIDEO mode wants increasing timestamps)."""


LINK_HAND_SIZES = 1.5
"""A detection continues a hand when its keypoints lie within this many hand sizes (wrist to middle MCP) of the
hand's last detection, on average: a hand moves far less between frames, two hands seldom overlap that much."""


MIRROR_SWAP = np.r_[0:5, 17:21, 13:17, 9:13, 5:9]
"""The keypoint order of a mirrored read: wrist and thumb as they are, the index and little finger chains swapped
and the middle and ring finger chains swapped."""
FINGERS = np.arange(5, NUM_KEYPOINTS)
"""The four fingers' keypoints, MCP to tip: what a mirrored read moves from one side of the hand to the other."""
MIRROR_MATCH = 0.5
"""A detection is the mirror image of the one before it when, with its fingers' labels swapped (MIRROR_SWAP), they
lie nearer the previous detection's than this share of their distance as labelled. A real hand cannot turn its
index to where its little finger was between two frames; a mirrored read moves them there at once. On the stub's
videos the mirrored reads' swapped distances were 0.05-0.18 of a hand size against 0.18-0.52 as labelled."""


@dataclass(frozen=True)
class Detection:
    """One hand MediaPipe found in one frame."""

    uv: np.ndarray
    """(21, 2) keypoints, pixels."""
    world: np.ndarray
    """(21, 3) world landmarks, meters."""
    score: float
    """MediaPipe's handedness score for the requested side, 0..1."""


@dataclass(frozen=True)
class HandTrack:
    """One hand over T frames as MediaPipe saw it. Undetected frames hold NaN."""

    uv: np.ndarray
    """(T, 21, 2) keypoints, pixels of the frame (u right, v down)."""
    world: np.ndarray
    """(T, 21, 3) MediaPipe world landmarks, meters, around the hand's centre, camera-aligned axes."""
    confidence: np.ndarray
    """(T,) MediaPipe's handedness score for the requested side (0 where not detected), 0..1: reported, never
    used to drop a frame."""
    detected: np.ndarray
    """(T,) bool, the requested hand was found."""
    landmarker_s: float
    """Seconds spent inside MediaPipe, all frames."""

    @property
    def frames(self) -> int:
        return len(self.detected)


class HandKeypointDetector:
    """Loads the hand landmarker bundle once and tracks one hand through each video given to `track`.

    Not thread-safe: a worker holds one. Between videos the landmarker sees one blank frame, which drops the hand
    it was tracking, so every video starts from palm detection exactly as on a fresh landmarker.
    """

    def __init__(self, model_path: Path) -> None:
        self._model = Path(model_path).read_bytes()
        self._landmarkers: dict[int, vision.HandLandmarker] = {}
        self._clock_ms = 0

    def _landmarker(self, num_hands: int) -> vision.HandLandmarker:
        if num_hands not in self._landmarkers:
            options = vision.HandLandmarkerOptions(
                base_options=BaseOptions(model_asset_buffer=self._model),
                running_mode=vision.RunningMode.VIDEO,
                num_hands=num_hands,
                min_hand_detection_confidence=MIN_SCORE,
                min_hand_presence_confidence=MIN_SCORE,
                min_tracking_confidence=MIN_SCORE,
            )
            self._landmarkers[num_hands] = vision.HandLandmarker.create_from_options(options)
        return self._landmarkers[num_hands]

    def warm_up(self) -> None:
        """Create the one-hand landmarker now (worker start), not on the first job."""
        self._landmarker(1)

    def track(
        self, frames: np.ndarray, fps: float, hand: HandSide, on_frame: Callable[[int], None] | None = None
    ) -> HandTrack:
        """Track the `hand` hand through RGB uint8 frames (T, H, W, 3) played at `fps`.

        One hand is tracked first, and every detection of it is kept whatever its label. When most of its labels
        name the other side, either the labels are wrong or a second hand is in the video: it is tracked again with
        two hands, the detections are linked into hands by continuity (_follow), and the hand whose labels favour
        the requested side most is kept; with never two hands at once, that is the one hand there is.

        `on_frame(i)` is called after every read of frame i, in the order of the reads: the two-hand pass and the
        backward passes read frames again.
        """
        detections, spent = self._run(frames, fps, 1, hand, on_frame)
        scores = [found[0].score for found in detections if found]
        if scores and sum(score >= 0.5 for score in scores) * 2 < len(scores):
            detections, more = self._run(frames, fps, 2, hand, on_frame)
            spent += more
        picked, more = self._track_back(frames, fps, hand, _follow(detections), on_frame)
        return _track_of(picked, spent + more)

    def _run(
        self, frames: np.ndarray, fps: float, num_hands: int, hand: HandSide, on_frame: Callable[[int], None] | None
    ) -> tuple[list[list[Detection]], float]:
        """Every frame's detections, and the seconds spent inside MediaPipe."""
        landmarker = self._landmarker(num_hands)
        self._reset(landmarker, frames[0])
        spent = self._prime(landmarker, frames[0], fps)
        start = self._clock_ms
        out: list[list[Detection]] = []
        for i, frame in enumerate(frames):
            # The clock moves past each timestamp before its call: a call or callback that raises (a cancel) leaves
            # it ahead of every timestamp the landmarker has seen, so the next video's reset is later still.
            self._clock_ms = start + _timestamp_ms(i + 1, fps)
            found, seconds = _detect(landmarker, frame, start + _timestamp_ms(i, fps), hand)
            out.append(found)
            spent += seconds
            if on_frame is not None:
                on_frame(i)
        return out, spent

    def _track_back(
        self,
        frames: np.ndarray,
        fps: float,
        hand: HandSide,
        picked: list[Detection | None],
        on_frame: Callable[[int], None] | None,
    ) -> tuple[list[Detection | None], float]:
        """The followed hand's detections (`picked`, one per frame) with the frames before each re-detection filled
        in by tracking the hand backward from it; and the seconds spent inside MediaPipe.

        Once the forward pass has lost the hand, only the palm detector can find it again, and it misses hands
        that the landmark model, started from a nearby frame's hand, still reads: a hand closed on an object, a
        hand coming into view. Each frame where the hand is found again after frames without it starts a
        backward pass (primed on that frame, as a video's first frame is), which runs through the frames before
        it until the landmarker loses the hand or a detection does not continue it (LINK_HAND_SIZES). The frames
        it finds are checked by the hand fit like every other. The extractor runs on a finished video, so the
        order is free. A video the forward pass saw whole costs nothing more, and the backward passes together
        call the landmarker at most once per frame of the video (a hand found and lost every other frame would
        otherwise cost a priming per frame), the earliest re-detections first: the first frame is the origin of
        every displacement."""
        landmarker = self._landmarker(1)
        picked, spent = list(picked), 0.0
        calls_left = len(frames)
        found_again = [(i, d) for i, d in enumerate(picked) if d is not None and i > 0 and picked[i - 1] is None]
        for start, last in found_again:
            if calls_left < PRIME_FRAMES + 2:
                break
            self._reset(landmarker, frames[start])
            spent += self._prime(landmarker, frames[start], fps)
            calls_left -= PRIME_FRAMES + 1
            frame = start - 1
            while frame >= 0 and picked[frame] is None and calls_left > 0:
                found, seconds = _detect(landmarker, frames[frame], self._advance(_timestamp_ms(1, fps)), hand)
                spent += seconds
                calls_left -= 1
                if on_frame is not None:
                    on_frame(frame)
                distances = [_distance(last, detection) for detection in found]
                if not distances or min(distances) > LINK_HAND_SIZES:
                    break
                picked[frame] = last = found[int(np.argmin(distances))]
                frame -= 1
        return picked, spent

    def _prime(self, landmarker: vision.HandLandmarker, first: np.ndarray, fps: float) -> float:
        """Show the landmarker the first frame PRIME_FRAMES times before the video; returns the seconds spent.

        Its first look at a video comes from the palm detector's rough box, and every later frame's box from the
        landmarks before it: on the first frame alone the wrist came out 20-40 px off on the stub planner's videos,
        converging over about ten frames. Repeating the first frame lets the box settle there before frame 0 is
        measured (wrist error 9-19 px), and frame 0 is the origin of every displacement."""
        image = mp.Image(image_format=mp.ImageFormat.SRGB, data=np.ascontiguousarray(first))
        tick = time.perf_counter()
        for _ in range(PRIME_FRAMES):
            landmarker.detect_for_video(image, self._advance(_timestamp_ms(1, fps)))
        return time.perf_counter() - tick

    def _reset(self, landmarker: vision.HandLandmarker, like: Iterable[np.ndarray]) -> None:
        blank = mp.Image(image_format=mp.ImageFormat.SRGB, data=np.zeros_like(like))
        self._clock_ms += RESET_GAP_MS
        landmarker.detect_for_video(blank, self._advance(RESET_GAP_MS))

    def _advance(self, step_ms: int) -> int:
        """The clock's time for the next landmarker call, the clock moved `step_ms` past it first (see _run)."""
        stamp = self._clock_ms
        self._clock_ms += step_ms
        return stamp

    def close(self) -> None:
        for landmarker in self._landmarkers.values():
            landmarker.close()
        self._landmarkers.clear()


def _detect(
    landmarker: vision.HandLandmarker, frame: np.ndarray, timestamp_ms: int, hand: HandSide
) -> tuple[list[Detection], float]:
    """The hands the landmarker finds in one RGB frame (H, W, 3) at `timestamp_ms`, and the seconds it took."""
    height, width = frame.shape[:2]
    image = mp.Image(image_format=mp.ImageFormat.SRGB, data=np.ascontiguousarray(frame))
    tick = time.perf_counter()
    result = landmarker.detect_for_video(image, timestamp_ms)
    seconds = time.perf_counter() - tick
    found = [
        Detection(
            np.array([(p.x * width, p.y * height) for p in landmarks]),
            np.array([(p.x, p.y, p.z) for p in world]),
            _score(categories, hand),
        )
        for landmarks, world, categories in zip(result.hand_landmarks, result.hand_world_landmarks, result.handedness)
    ]
    return found, seconds


def _timestamp_ms(frame: int, fps: float) -> int:
    """The time of `frame` at `fps` from the video's first frame, in the whole milliseconds MediaPipe takes, each
    frame at least 1 ms after the one before: VIDEO mode wants them increasing, and above 1000 frames/s the real
    times would round to the same millisecond."""
    return max(round(frame * 1000.0 / fps), frame)


def _score(categories: list[Any], hand: HandSide) -> float:
    """MediaPipe's handedness score for the `hand` side, 0..1 (its top category's score, or one less it)."""
    top = categories[0]
    return float(top.score) if LABELS.get(top.category_name) == hand else 1.0 - float(top.score)


def _follow(detections: list[list[Detection]]) -> list[Detection | None]:
    """Per frame, the detection of one hand followed through the video. With never two hands in one frame, that
    is every detection (the hand may leave the frame and come back anywhere). Otherwise detections are linked into
    hands by the nearest keypoints to each hand's last detection (within LINK_HAND_SIZES of its size), and the hand
    whose handedness scores for the requested side sum highest is kept."""
    if all(len(found) <= 1 for found in detections):
        return [found[0] if found else None for found in detections]
    hands: list[dict[int, Detection]] = []
    for i, found in enumerate(detections):
        free = list(range(len(hands)))
        for detection in sorted(found, key=lambda d: -d.score):
            reach = [(_distance(hands[h][max(hands[h])], detection), h) for h in free]
            near = [(d, h) for d, h in reach if d <= LINK_HAND_SIZES]
            if near:
                h = min(near)[1]
                hands[h][i] = detection
                free.remove(h)
            else:
                hands.append({i: detection})
    if not hands:
        return [None] * len(detections)
    best = max(hands, key=lambda h: sum(d.score for d in h.values()))
    return [best.get(i) for i in range(len(detections))]


def _distance(a: Detection, b: Detection) -> float:
    """Mean keypoint distance of two detections over the first one's size (its wrist to middle MCP)."""
    size = max(float(np.linalg.norm(a.uv[9] - a.uv[0])), 1.0)
    return float(np.linalg.norm(a.uv - b.uv, axis=1).mean()) / size


def mirrored_frames(track: HandTrack) -> np.ndarray:
    """(T,) bool: the detected frames whose landmarks MediaPipe read as the mirror image of the hand (its index
    where the little finger is, its thumb beyond the little finger), whatever the hand's label there.

    A closed pinch seen from the side looks nearly the same either way round, and MediaPipe flips between the two
    reads: on the stub's videos it read 58 of 1176 frames mirrored, most of them in a hold, where the mirrored
    thumb and index tips lie far apart (a closed pinch read 0.8 of open: a close event 14 frames late). The
    detections are split where consecutive ones are each other's mirror image (MIRROR_MATCH), which alternates
    two reads; of the two, the one whose handedness scores for the requested side sum lower is the mirrored one.
    Only that comparison within one video uses the label: its level says little on a hand MediaPipe was not
    trained on. A rule on the level itself (a score 0.3 below the video's median; as good on the stub) took the
    open hand for mirrored in a mesh hand video whose labels read 0.2-0.5 open and 0.97 closed."""
    rows = np.flatnonzero(track.detected)
    before, after = track.uv[rows[:-1]], track.uv[rows[1:]]
    labelled = np.linalg.norm(after[:, FINGERS] - before[:, FINGERS], axis=-1).mean(axis=1)
    swapped = np.linalg.norm(after[:, MIRROR_SWAP[FINGERS]] - before[:, FINGERS], axis=-1).mean(axis=1)
    flipped = np.zeros(track.frames, bool)
    flipped[rows[1:]] = np.cumsum(swapped < MIRROR_MATCH * labelled) % 2 == 1
    scores = track.confidence[rows]
    first_read_mirrored = scores[flipped[rows]].sum() > scores[~flipped[rows]].sum()
    return track.detected & (flipped != first_read_mirrored)


def _track_of(picked: list[Detection | None], spent: float) -> HandTrack:
    count = len(picked)
    uv = np.full((count, NUM_KEYPOINTS, 2), np.nan)
    world = np.full((count, NUM_KEYPOINTS, 3), np.nan)
    confidence = np.zeros(count)
    for i, detection in enumerate(picked):
        if detection is not None:
            uv[i], world[i], confidence[i] = detection.uv, detection.world, detection.score
    return HandTrack(uv, world, confidence, np.isfinite(uv[:, 0, 0]), spent)
