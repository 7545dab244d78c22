"""Where a plan's stage artifacts live, and the two steps that publish a stage: adopting the chosen candidate's
files as the stage's own, and joining the chosen stages into the plan's `video.mp4`.

    stages/<k>/video.mp4, stage.json, history.safetensors (+ truth.json, depth.png from the stub): the stage
    stages/<k>/candidates/<i>/...: candidate i (1-based) of a best-of-N stage, the same files plus
        trajectory.json, commands.json (with a robot), score.json, and problem.json when a step failed
"""

from collections.abc import Callable

import numpy as np

from shared.store import Store
from shared.video import decode_frames, encode_mp4

VIDEO, STAGE_JSON, HISTORY = "video.mp4", "stage.json", "history.safetensors"
ADOPTED = (VIDEO, HISTORY, "truth.json", "depth.png")
"""A chosen candidate's files that become the stage's own (truth and depth exist with the stub backend only);
stage.json is written afresh, with every candidate's score."""
PROBLEM, SCORE = "problem.json", "score.json"


def stage_folder(stage: int) -> str:
    return f"stages/{stage}"


def candidate_folder(stage: int, candidate: int) -> str:
    return f"stages/{stage}/candidates/{candidate}"


Put = Callable[[str, bytes], None]
"""Writes one artifact of the plan: a job's fenced `JobContext.put`."""


def adopt(store: Store, plan_id: str, stage: int, candidate: int, put: Put) -> None:
    """Copy candidate `candidate`'s files of stage `stage` to the stage's folder."""
    for name in ADOPTED:
        source = f"{candidate_folder(stage, candidate)}/{name}"
        if store.exists(plan_id, source):
            put(f"{stage_folder(stage)}/{name}", store.get(plan_id, source))


def write_plan_video(store: Store, plan_id: str, history_frames: int, last_stage: int, fps: float, put: Put) -> None:
    """`video.mp4`: stages 1..last_stage joined, each later stage without the `history_frames` it repeats (the
    reference appends all 49 frames of every stage, so its history frames appear twice)."""
    parts = [decode_frames(store.get(plan_id, f"{stage_folder(k)}/{VIDEO}")) for k in range(1, last_stage + 1)]
    put(VIDEO, encode_mp4(np.concatenate([parts[0]] + [p[history_frames:] for p in parts[1:]]), fps))
