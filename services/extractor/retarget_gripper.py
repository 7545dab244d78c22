"""Retargeting the human hand to a parallel-jaw gripper: grasp intent, width and grasp frames.

Grasp intent comes from the thumb-index aperture in units of the hand's own palm size (so a scale error of the
monocular lift does not move the thresholds; the pipeline measures it in the image, see
pipeline._image_aperture_ratio, filled in over MediaPipe's mirrored reads, pipeline._aperture_frames) and from the
hand's speed:
- the hand is closed while the aperture, median-filtered over STATE_FILTER_FRAMES, stays below CLOSE_SHARE of
  the hand's open level and open again once it rises above OPEN_SHARE of it (hysteresis: noise around one
  threshold cannot flicker the state); the open level is the video's own (OPEN_LEVEL_PERCENTILE), since how wide a
  pinch looks in the image varies from hand to hand and view to view; a closing counts as a grasp only if the
  wrist is slower than MAX_GRASP_SPEED then, since people stop to grasp and a pinch in passing is not one;
- the event frames are then placed where a hand's closing ends and its opening begins: the aperture's crossing of
  the level midway between open and closed (where the change is steepest, so least sensitive to noise) plus, for
  a close, or minus, for an open, half a closing's duration.

The gripper width follows the aperture less the pad gap, 0 while closed (the gripper closes on the object under
force control), within 0..MAX_GRIPPER_WIDTH_M. The grasp frame at each close event sits at the pinch point (midpoint
of the thumb and index tips) with the closing axis y from thumb to index and the approach axis z along the palm
normal into the palm, made orthogonal to y; x = y cross z. Precomputed grasp candidates (e.g. GraspNet poses
consistent with the scene geometry) can replace the heuristic frame through GraspCandidateSource.
"""

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
from scipy.ndimage import median_filter
from scipy.spatial.transform import Rotation

from shared.geometry import INDEX_TIP, THUMB_TIP
from shared.schemas.common import HandSide
from shared.schemas.trajectory import MAX_GRIPPER_WIDTH_M

PAD_GAP = 0.02
"""Thumb-tip to index-tip keypoint distance when the finger pads touch (each keypoint sits about 1 cm inside its
pad), meters: the aperture at which the jaws would touch."""
CLOSE_SHARE, OPEN_SHARE = 0.7, 0.85
"""Shares of the open level below which the hand counts as closed, above which as open again. On the stub
planner's videos MediaPipe's image aperture of a closed pinch reached 0.8 of the open level in single frames
(median 0.3-0.65), and an open hand dropped to 0.75 of it."""
OPEN_LEVEL_PERCENTILE = 90.0
"""Percentile of the filtered aperture ratio over the video taken as the hand's open level."""
MIN_OPEN_LEVEL = 0.85
"""The open level is at least this aperture over palm size (an open adult hand's thumb-index tip distance is
about its palm size): a video that stays closed throughout has no open frames of its own to measure."""
STATE_FILTER_FRAMES = 5
"""Width of the centred median filter (frames) the open/closed state is decided on: MediaPipe's fingertips of a
closed hand jump for a frame or two (aperture ratios of 0.1 to 0.8 within a hold). The event frames themselves are
placed on the unfiltered ratio. Centred, not causal: extraction runs on the whole video."""
HALF_TRANSITION_S = 0.175
"""Half the time a hand takes to close on an object or to open from it (a pinch closes in about 0.3-0.4 s; half of
0.35 s): a closing ends this long after its aperture crosses midway between the open and closed levels, an opening
began this long before."""
LEVEL_FRAMES = 8
"""Frames on either side of a state change whose median aperture gives the open and the closed level."""
MAX_GRASP_SPEED = 0.5
"""Wrist speed (m/s) above which a closing is not taken as a grasp."""
CANDIDATE_GATE_M = 0.05
"""A precomputed grasp candidate replaces the heuristic grasp only within this distance of the pinch point."""


@dataclass(frozen=True)
class GraspPose:
    frame: int
    position: np.ndarray
    """(3,) pinch point in C0, meters."""
    rotation: np.ndarray
    """(3, 3) columns x, y (closing), z (approach) in C0."""

    def quaternion_wxyz(self) -> np.ndarray:
        return Rotation.from_matrix(self.rotation).as_quat(scalar_first=True)


@dataclass(frozen=True)
class GraspCandidate:
    """A grasp proposed by a scene-geometry model, in C0."""

    position: np.ndarray
    rotation: np.ndarray
    score: float


class GraspCandidateSource(Protocol):
    """Grasp candidates for a frame of the video (e.g. from GraspNet on that frame's point cloud)."""

    def candidates(self, frame: int) -> Sequence[GraspCandidate]: ...


@dataclass(frozen=True)
class GripperResult:
    width: np.ndarray
    """(T,) meters, 0..MAX_GRIPPER_WIDTH_M."""
    closed: np.ndarray
    """(T,) bool, the gripper is commanded closed."""
    events: list[tuple[int, Literal["close", "open"]]]
    grasps: list[GraspPose]


def retarget_gripper(
    keypoints: np.ndarray,
    palm_rotations: np.ndarray,
    wrist_speed: np.ndarray,
    aperture_ratio: np.ndarray,
    palm_size: float,
    hand: HandSide,
    fps: float,
    candidates: GraspCandidateSource | None = None,
    measured: np.ndarray | None = None,
) -> GripperResult:
    """Gripper commands for keypoints (T, 21, 3) and palm rotations (T, 3, 3) in C0 (meters), the wrist speed
    (T,) (m/s), the thumb-index aperture over the palm size (T,) and the palm size (m), for a video at `fps`;
    `measured` (T,) marks the frames that were measured rather than filled in (all when None)."""
    closed, events = grasp_events(aperture_ratio, wrist_speed, fps, measured)
    width = np.where(closed, 0.0, np.clip(aperture_ratio * palm_size - PAD_GAP, 0.0, MAX_GRIPPER_WIDTH_M))
    grasps = []
    for frame, kind in events:
        if kind == "close":
            pose = pinch_pose(frame, keypoints[frame], palm_rotations[frame], hand)
            grasps.append(pose if candidates is None else choose_candidate(pose, candidates.candidates(frame)))
    return GripperResult(width, closed, events, grasps)


def grasp_events(
    ratio: np.ndarray, speed: np.ndarray, fps: float, measured: np.ndarray | None = None
) -> tuple[np.ndarray, list[tuple[int, Literal["close", "open"]]]]:
    """Closed state per frame and the close/open events for aperture/palm-size ratios (T,) and wrist speeds (T,)
    (m/s) of a video at `fps`; `measured` (T,) marks the frames whose ratio was measured rather than filled in
    (all when None)."""
    filtered = _state_filter(ratio)
    open_level = max(float(np.percentile(filtered, OPEN_LEVEL_PERCENTILE)), MIN_OPEN_LEVEL)
    state = _hysteresis(filtered / open_level, speed)
    closed = np.full(len(ratio), state[0])
    events: list[tuple[int, Literal["close", "open"]]] = []
    changes = [0, *(np.flatnonzero(np.diff(state.astype(int))) + 1), len(ratio)]
    shift = HALF_TRANSITION_S * fps
    for previous, t, following in zip(changes, changes[1:], changes[2:]):
        before = float(np.median(ratio[max(previous, t - LEVEL_FRAMES) : t]))
        after = float(np.median(ratio[t : min(following, t + LEVEL_FRAMES)]))
        middle = _crossing(
            ratio,
            (before, after),
            max(previous, t - LEVEL_FRAMES),
            t,
            2 * shift,
            np.ones(len(ratio), bool) if measured is None else measured,
        )
        closing = bool(state[t])
        event = int(np.clip(round(middle + shift if closing else middle - shift), previous, following - 1))
        kind: Literal["close", "open"] = "close" if closing else "open"
        events.append((event, kind))
        closed[event:] = closing
    return closed, events


def _state_filter(ratio: np.ndarray) -> np.ndarray:
    """The ratio (T,) median-filtered over STATE_FILTER_FRAMES. Before the first frame the window is mirrored, not
    padded with the first frame's value: that would count frame 0, MediaPipe's least reliable (keypoints._prime),
    three times in the first window and twice in the second, and on a stub video that starts closed, its one
    wide-open reading of the pinch made a close event out of the hold. The end is padded with the last value
    (mirrored there as well, a held pinch on another stub video read as opening 7 frames before the end)."""
    half = STATE_FILTER_FRAMES // 2
    return median_filter(np.pad(ratio, (half, 0), mode="reflect"), STATE_FILTER_FRAMES, mode="nearest")[half:]


def _hysteresis(share: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """Closed (True) or open per frame for apertures as shares of the open level: closes below CLOSE_SHARE while
    slower than MAX_GRASP_SPEED, opens above OPEN_SHARE; starts closed if the first frame is below CLOSE_SHARE."""
    closed = np.empty(len(share), bool)
    state = bool(share[0] < CLOSE_SHARE)
    for t, (r, v) in enumerate(zip(share, speed)):
        if state and r > OPEN_SHARE:
            state = False
        elif not state and r < CLOSE_SHARE and v <= MAX_GRASP_SPEED:
            state = True
        closed[t] = state
    return closed


def _crossing(
    ratio: np.ndarray, levels: tuple[float, float], first: int, last: int, duration: float, measured: np.ndarray
) -> float:
    """Fractional frame in first..last where `ratio` last crosses midway between `levels` (from, to), linear
    between frames; `last` when it does not within that span.

    Where the crossing falls between filled-in frames, the gap's straight line would invent a slow change that was
    never seen. It is placed instead from the first measured frame g after it: a change taking `duration` frames
    and a share s of the way from `levels[0]` to `levels[1]` at g crossed midway (s - 1/2) `duration` before g."""
    start, end = levels
    level = (start + end) / 2
    for t in range(last, first, -1):
        a, b = ratio[t - 1], ratio[t]
        if (a - level) * (b - level) > 0 or a == b:
            continue
        resumed = t + np.flatnonzero(measured[t:])
        if (measured[t - 1] and measured[t]) or not len(resumed):
            return t - 1 + (level - a) / (b - a)
        g = int(resumed[0])
        share = float(np.clip((start - ratio[g]) / (start - end), 0.0, 1.0))
        gap_start = t - 1 - np.flatnonzero(measured[t - 1 :: -1])[0] if measured[:t].any() else first
        return float(np.clip(g - (share - 0.5) * duration, gap_start, g))
    return float(last)


def pinch_pose(frame: int, keypoints: np.ndarray, palm_rotation: np.ndarray, hand: HandSide) -> GraspPose:
    """Grasp frame at the pinch point: y thumb to index, z into the palm (palm_frame's z for a right hand, its
    opposite for a left one, whose palm frame is mirrored), x = y cross z."""
    thumb, index = keypoints[THUMB_TIP], keypoints[INDEX_TIP]
    y = index - thumb
    y /= np.linalg.norm(y)
    z = palm_rotation[:, 2] * (1.0 if hand == "right" else -1.0)
    z = z - np.dot(z, y) * y
    z /= np.linalg.norm(z)
    return GraspPose(frame, (thumb + index) / 2, np.stack([np.cross(y, z), y, z], axis=1))


def choose_candidate(pose: GraspPose, candidates: Sequence[GraspCandidate]) -> GraspPose:
    """The candidate nearest the heuristic pinch pose (distance plus 5 cm per radian of rotation), if one lies
    within CANDIDATE_GATE_M of it; otherwise the heuristic pose."""
    best, best_cost = None, np.inf
    for c in candidates:
        distance = float(np.linalg.norm(c.position - pose.position))
        if distance > CANDIDATE_GATE_M:
            continue
        angle = Rotation.from_matrix(pose.rotation.T @ c.rotation).magnitude()
        cost = distance + 0.05 * angle
        if cost < best_cost:
            best, best_cost = c, cost
    if best is None:
        return pose
    return GraspPose(pose.frame, np.asarray(best.position, float), np.asarray(best.rotation, float))
