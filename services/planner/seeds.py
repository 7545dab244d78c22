"""The seed of each stage and candidate, derived from the plan's seed.

    seed(k, i) = (plan seed + 1000 * (k - 1) + (i - 1)) mod 2^32     stage k = 1.., candidate i = 1..samples

Stage 1's first candidate keeps the plan's seed; every other stage and candidate of a plan starts from other noise
(the reference reused one seed for every stage, so all its stages started from identical noise).
"""

SEED_SPACE = 2**32
STAGE_STRIDE = 1000
"""Seeds between consecutive stages: far above the largest `samples` (8), so no two of a plan's seeds coincide."""


def stage_seed(plan_seed: int, stage: int, candidate: int = 1) -> int:
    return (plan_seed + STAGE_STRIDE * (stage - 1) + (candidate - 1)) % SEED_SPACE
