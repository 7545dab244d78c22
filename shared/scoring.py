"""How executable a candidate plan is: the score that ranks the candidates of a best-of-N stage.

    score = sum(w_c * c for the components c that exist) / sum(w_c for the same components)

Components, each in [0, 1] (higher is better), and their weights:
- measured_fraction (0.30): frames whose hand was measured (explained by the extractor's hand model);
- camera_stillness (0.10): 1 - camera-motion score / the extractor's threshold, clipped (the paper filtered its
  training data on camera motion, since camera motion breaks deployment);
- ik_reached_fraction (0.30): waypoints the robot's IK reached (only when the plan has a robot);
- joint_limit_margin (0.10): the smallest distance of a commanded joint to its nearer limit, over half its range
  (only with a robot);
- smoothness (0.20): 1 / (1 + mean wrist jerk / 50 m/s^3).
A candidate whose extraction failed (no hand found) scores 0.
"""

import numpy as np

from shared.schemas.commands import RobotCommands
from shared.schemas.stage import CandidateScore
from shared.schemas.trajectory import HandTrajectory

WEIGHTS = {
    "measured_fraction": 0.30,
    "camera_stillness": 0.10,
    "ik_reached_fraction": 0.30,
    "joint_limit_margin": 0.10,
    "smoothness": 0.20,
}
JERK_SCALE = 50.0
"""m/s^3: the mean wrist jerk at which smoothness is 1/2; the stub's smooth reaches measure 38-58 m/s^3 through
the extractor (seeds 0-3), a jittery track several times that."""


def measured_fraction(trajectory: HandTrajectory) -> float:
    """Fraction of frames whose hand the extractor's hand model explained (`measured`)."""
    return sum(1 for frame in trajectory.frames if frame.measured) / trajectory.frame_count


def joint_limit_margin(commands: RobotCommands) -> float:
    """min over points and joints of min(q - lower, upper - q) / ((upper - lower) / 2), clipped to [0, 1]."""
    limits = {joint.joint: joint for joint in commands.limits.joints}
    lower = np.array([limits[name].lower for name in commands.joint_names])
    upper = np.array([limits[name].upper for name in commands.joint_names])
    positions = np.array([point.positions for point in commands.points])
    margin = np.minimum(positions - lower, upper - positions) / ((upper - lower) / 2.0)
    return float(np.clip(margin.min(), 0.0, 1.0))


def score_candidate(
    stage: int,
    candidate: int,
    seed: int,
    trajectory: HandTrajectory | None,
    commands: RobotCommands | None,
    problem: str | None = None,
) -> CandidateScore:
    """The candidate's score from its trajectory (None: extraction failed, with `problem` saying why) and its
    commands (None without a robot, or when execution could not run)."""
    fields: dict[str, float | None] = dict.fromkeys(WEIGHTS)
    extra: dict[str, float | None] = {"camera_motion": None, "mean_jerk": None}
    if trajectory is not None:
        fields["measured_fraction"] = measured_fraction(trajectory)
        if trajectory.camera_motion is not None:
            motion = trajectory.camera_motion
            extra["camera_motion"] = motion.score
            fields["camera_stillness"] = float(np.clip(1.0 - motion.score / motion.threshold, 0.0, 1.0))
        if trajectory.quality is not None:
            extra["mean_jerk"] = trajectory.quality.mean_jerk
            fields["smoothness"] = 1.0 / (1.0 + trajectory.quality.mean_jerk / JERK_SCALE)
    if commands is not None:
        fields["ik_reached_fraction"] = commands.ik.reached_fraction
        fields["joint_limit_margin"] = joint_limit_margin(commands)
    present = {name: value for name, value in fields.items() if value is not None}
    total = sum(WEIGHTS[name] for name in present)
    score = sum(WEIGHTS[name] * value for name, value in present.items()) / total if trajectory and total else 0.0
    return CandidateScore(
        stage=stage,
        candidate=candidate,
        seed=seed,
        score=round(score, 6),
        **fields,
        **extra,
        weights=WEIGHTS,
        problem=problem,
    )


def choose(scores: list[CandidateScore]) -> list[CandidateScore]:
    """The scores with the best candidate marked `chosen`: the highest score, the lowest index among equals."""
    best = max(scores, key=lambda s: (s.score, -s.candidate))
    return [s.model_copy(update={"chosen": s.candidate == best.candidate}) for s in scores]
