"""Adult hand dimensions for the mesh hand: survey percentiles of hand length and breadth, and bone proportions.

Hand length (wrist crease to the tip of the middle finger) and hand breadth (across the metacarpal heads) are the
5th / 50th / 95th percentiles for British adults aged 19-65 in S. Pheasant and C. Haslegrave, *Bodyspace*, 3rd
ed. (2006), table 10.1: men 173 / 189 / 205 mm long and 78 / 87 / 95 mm broad, women 159 / 174 / 189 mm and
69 / 76 / 83 mm. The mixed adult population is approximated by the women's 5th percentile, the mean of the two
medians and the men's 95th percentile.

Bone lengths (joint centre to joint centre, mm, adult means) follow the radiographic phalanx and metacarpal lengths
tabulated by A. Buryanov and V. Kotiuk, "Proportions of hand segments", Int. J. Morphol. 28(3), 2010; only their
ratios are used: every length is scaled to the survey hand length, every breadth to the survey hand breadth.
Finger radii, the knuckle arch and the thumb's rest direction are estimates read off hand photographs, not survey
figures.

Hand frame (meters): origin at the wrist keypoint, y toward the middle finger's knuckle, z the palm normal (out of
the palm), x = y cross z, which for a right hand points to the thumb side. It is the palm frame of
shared.geometry.palm_frame up to the small angle the knuckle row makes with the wrist.
"""

from dataclasses import dataclass
from typing import Literal

import numpy as np

HandSize = Literal["p5", "p50", "p95"]

HAND_LENGTH_MM: dict[HandSize, float] = {"p5": 159.0, "p50": (189.0 + 174.0) / 2, "p95": 205.0}
HAND_BREADTH_MM: dict[HandSize, float] = {"p5": 69.0, "p50": (87.0 + 76.0) / 2, "p95": 95.0}

REFERENCE_LENGTH_MM = 189.0
REFERENCE_BREADTH_MM = 87.0
"""The men's median hand the bone lengths below are taken for."""

FINGER_BONES_MM = {
    "index": (39.8, 22.4, 15.8),
    "middle": (44.6, 26.3, 17.4),
    "ring": (41.4, 25.7, 17.3),
    "pinky": (32.7, 18.1, 16.4),
}
"""Proximal, middle and distal phalanx of each finger (Buryanov and Kotiuk)."""
THUMB_BONES_MM = (46.2, 31.6, 23.0)
"""Thumb metacarpal, proximal and distal phalanx (Buryanov and Kotiuk)."""
FINGERTIP_PAD_MM = 3.5
"""Soft tissue beyond the distal phalanx's end, where MediaPipe puts a fingertip."""

KNUCKLE_X = {"index": 0.32, "middle": 0.11, "ring": -0.10, "pinky": -0.30}
"""Knuckle (MCP) centres across the hand, fractions of the hand breadth, + toward the thumb."""
KNUCKLE_Y = {"index": 0.955, "middle": 1.0, "ring": 0.95, "pinky": 0.865}
"""Knuckle distance from the wrist along the hand, fractions of the middle knuckle's."""
KNUCKLE_Z_MM = {"index": -1.0, "middle": -3.0, "ring": -2.0, "pinky": 0.0}
"""The transverse arch: knuckles stand out toward the back of the hand (-z), the middle one most."""
FINGER_SPLAY_DEG = {"index": 4.0, "middle": 0.0, "ring": -4.0, "pinky": -9.0}
"""Rest direction of each finger about the palm normal, + toward the thumb (fingers fan out slightly)."""
FINGER_RADIUS_MM = {"index": 10.0, "middle": 10.2, "ring": 9.5, "pinky": 8.5}
"""Half the finger's breadth at its base for the reference hand; phalanges taper toward the tip."""
THUMB_CMC_MM = (24.0, 24.0, 6.0)
"""Thumb carpometacarpal joint in the reference hand frame (toward the thumb, along the hand, into the palm)."""
THUMB_REST_DIRECTION = (0.50, 0.78, 0.38)
"""Direction of the thumb metacarpal in the flat hand (unnormalised), in the hand frame."""
THUMB_RADIUS_MM = 11.0


@dataclass(frozen=True)
class HandDimensions:
    """One hand's rest geometry in the hand frame, meters."""

    size: HandSize
    length: float
    breadth: float
    knuckles: dict[str, np.ndarray]
    """Finger name -> MCP joint centre (3,)."""
    finger_bones: dict[str, tuple[float, float, float]]
    """Finger name -> proximal, middle, distal joint-to-joint length (the distal one to the fingertip)."""
    thumb_cmc: np.ndarray
    thumb_bones: tuple[float, float, float]
    """Metacarpal, proximal, distal (to the tip)."""
    finger_radius: dict[str, float]
    thumb_radius: float


def hand_dimensions(size: HandSize) -> HandDimensions:
    """The rest geometry of a hand of the given population percentile."""
    length_scale = HAND_LENGTH_MM[size] / REFERENCE_LENGTH_MM / 1000
    breadth_scale = HAND_BREADTH_MM[size] / REFERENCE_BREADTH_MM / 1000
    bones = {name: (p, m, d + FINGERTIP_PAD_MM) for name, (p, m, d) in FINGER_BONES_MM.items()}
    # The middle finger plus the wrist-to-knuckle distance makes the survey's hand length.
    middle_knuckle_mm = REFERENCE_LENGTH_MM - sum(bones["middle"])
    knuckles = {
        name: np.array(
            [
                KNUCKLE_X[name] * REFERENCE_BREADTH_MM * breadth_scale,
                KNUCKLE_Y[name] * middle_knuckle_mm * length_scale,
                KNUCKLE_Z_MM[name] * breadth_scale,
            ]
        )
        for name in FINGER_BONES_MM
    }
    cmc = np.array(THUMB_CMC_MM) * [breadth_scale, length_scale, breadth_scale]
    return HandDimensions(
        size=size,
        length=HAND_LENGTH_MM[size] / 1000,
        breadth=HAND_BREADTH_MM[size] / 1000,
        knuckles=knuckles,
        finger_bones={name: tuple(b * length_scale for b in lengths) for name, lengths in bones.items()},
        thumb_cmc=cmc,
        thumb_bones=(
            THUMB_BONES_MM[0] * length_scale,
            THUMB_BONES_MM[1] * length_scale,
            (THUMB_BONES_MM[2] + FINGERTIP_PAD_MM) * length_scale,
        ),
        finger_radius={name: r * breadth_scale for name, r in FINGER_RADIUS_MM.items()},
        thumb_radius=THUMB_RADIUS_MM * breadth_scale,
    )
