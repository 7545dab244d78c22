"""The depth of a closed hand levelled to the open hand's at the ends of each closure.

MediaPipe's keypoints of a hand shrink in the image when its fingers close: on the stub's pinches to 0.8-0.9 of
the true projection, the knuckles' span as much as the palm's length (issue 10). The articulated fit takes the
hand's size as known, so it reads the shrink as the hand moving away: its depth steps up by 10-25% as the hand
closes and back when it opens. A person's hand, though, is nearly still while it closes on an object or lets go
of it (the gripper's events assume the same: retarget_gripper.MAX_GRASP_SPEED), so the depth has no step there.

Each closed stretch of the video (between a close event and the next open event, or the video's start or end;
retarget_gripper.grasp_events on the image aperture, with every closure counted whatever the hand's speed) is
therefore shifted in log depth so that its level at each end meets the open hand's level beside it: the median
over LEVEL_S of measured frames on either side of the transition. Within a transition the shift ramps linearly.
Which level is right cannot be told from the landmarks; the open hand's is kept, as MediaPipe's open hands matched
the truth's size (palm lengths 0.9-1.1 of the true projection on the stub). A first-frame depth map then scales the
levelled video as a whole.

What it cannot tell apart: a hand that really moves along the ray while it closes loses that motion's share
across the transition (its speed along the ray times about a second). A line fitted through both sides, to carry
such motion across, was tried on the stub's videos and dropped: over windows this short the line's slope took up
the step itself (displacement error 5.0 cm, as without levelling, against 3.3).
"""

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from services.extractor.retarget_gripper import HALF_TRANSITION_S

LEVEL_S = 0.75
"""Seconds on either side of a transition whose median depth is that side's level: 12 frames at the planner's 16
fps. Chosen on the stub's videos (seeds 0-7; 4 to 48 frames tried: 4 and 6 left more of MediaPipe's frame-to-frame
jitter in the levels, 16 and more reached into the hand's own motion)."""
MIN_LEVEL_FRAMES = 3
"""Measured frames a side of a transition needs for its level; with fewer the closure is left as fitted."""

Event = tuple[int, Literal["close", "open"]]


@dataclass(frozen=True)
class Closures:
    """The hand's close and open events (frame, kind) in a video at `fps`."""

    events: Sequence[Event]
    fps: float


def closure_shifts(log_depth: np.ndarray, measured: np.ndarray, closures: Closures) -> np.ndarray:
    """(T,) shifts to add to the log depth (T,) of each frame (NaN where not `measured`) that level every closed
    stretch between the `closures` to the open hand's depth at its ends."""
    count = len(log_depth)
    ramp = 2.0 * HALF_TRANSITION_S * closures.fps
    width = LEVEL_S * closures.fps
    frames = np.arange(count)
    shifts = np.zeros(count)
    for start, end in _closed_stretches(closures.events, count):
        steps = []
        if start > 0:  # a closing: open before its transition, closed from the event on
            steps.append(_step(log_depth, measured, (start - ramp - width, start - ramp), (start, start + width)))
        if end < count:  # an opening: closed up to the event, open once its transition is over
            after = end + ramp + 1
            steps.append(_step(log_depth, measured, (after, after + width), (end - width + 1, end + 1)))
        known = [s for s in steps if s is not None]
        if not known:
            continue
        level = -float(np.mean(known))
        rise = np.clip((frames - (start - ramp)) / ramp, 0.0, 1.0) if start > 0 else np.ones(count)
        fall = np.clip((end + ramp - frames) / ramp, 0.0, 1.0) if end < count else np.ones(count)
        shifts += level * np.minimum(rise, fall)
    return shifts


def _closed_stretches(events: Sequence[Event], count: int) -> list[tuple[int, int]]:
    """(first, last + 1 or the open event's frame) of every closed stretch: from a close event (or the video's
    start, when its first event opens) to the next open event (or the video's end)."""
    stretches, start = [], None
    if events and events[0][1] == "open":
        start = 0
    for frame, kind in events:
        if kind == "close":
            start = frame
        elif start is not None:
            stretches.append((start, frame))
            start = None
    if start is not None:
        stretches.append((start, count))
    return stretches


def _step(
    log_depth: np.ndarray, measured: np.ndarray, open_span: tuple[float, float], closed_span: tuple[float, float]
) -> float | None:
    """Median log depth over the measured frames of `closed_span` less that of `open_span` (frame ranges, end
    excluded), None when either has fewer than MIN_LEVEL_FRAMES."""
    levels = []
    for first, last in (closed_span, open_span):
        window = np.arange(max(int(np.ceil(first)), 0), min(int(np.ceil(last)), len(log_depth)))
        window = window[measured[window]]
        if len(window) < MIN_LEVEL_FRAMES:
            return None
        levels.append(float(np.median(log_depth[window])))
    return levels[0] - levels[1]
