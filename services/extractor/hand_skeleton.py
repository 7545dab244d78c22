"""A kinematic 21-keypoint hand: a rigid palm and five finger chains, with adult-population proportions.

Hand frame H (a right hand, meters): origin at the wrist keypoint, +x radial (toward the thumb), +y distal (toward
the fingers), +z volar (out of the palm), the axes of shared.geometry.palm_frame. A left hand is the mirror image
(x -> -x). Each chain starts at its base keypoint (finger MCP, thumb CMC) and has three segments; in the chain's
rest frame (columns: x lateral, y along the finger, z the flexion side) the joint angles act as

    d_k = R_rest Rz(abduction) Rx(theta_1 + ... + theta_k) y,    keypoint_k = keypoint_{k-1} + length_k d_k,

so every flexion angle turns the finger toward its flexion side (the palm for a finger); the bounds forbid the
other way. The DIP joint follows the PIP (DIP_PER_PIP): each finger has 3 angles, the thumb 4 (CMC abduction and
flexion, MCP, IP): ANGLES = 16 per hand.

Sources of the proportions (for HAND_LENGTH_M = 1; `keypoints` scales them):
- segment lengths: L. Buchholz, T. Armstrong, S. Goldstein, "Anthropometric data for describing the kinematics of
  the human hand", Ergonomics 35(3), 1992, table 2: joint-centre-to-joint-centre lengths of every phalanx and the
  thumb's metacarpal as fractions of hand length (wrist crease to the middle fingertip);
- hand length and breadth: S. Pheasant, Bodyspace (British adults aged 19-65, the mean of the men's and women's
  medians);
- joint ranges: the American Academy of Orthopaedic Surgeons' average ranges of active motion (Joint Motion: Method
  of Measuring and Recording, 1965): finger MCP flexion 90 deg, PIP 100, DIP 90, thumb MCP 50, IP 80, CMC
  abduction 70; finger abduction about 20 deg each way (Buchholz et al.'s model uses the same).
"""

import numpy as np

HAND_BREADTH_M = 0.080
"""Adult hand breadth across the metacarpal heads, meters: the mean of the men's (85 mm) and women's (75 mm)
medians of British adults aged 19-65 (Pheasant, Bodyspace, table "hand breadth"; tabulated in the City University
of Hong Kong's online anthropometry, dimension 29)."""
KNUCKLE_INSET_M = 0.010
"""How far the index and little finger MCP joint centres lie inside the hand's outline at the knuckles (about half
a finger's width): the joint-centre spacing is the breadth less twice this."""
MCP_RECESSION_M = (0.002, 0.0, 0.005, 0.013)
"""How much nearer the wrist than the middle MCP the index, middle, ring and little finger MCPs lie, meters: the
knuckle line slopes toward the little finger, whose metacarpal is the shortest (an estimate from hand anatomy, not
a survey figure)."""
HAND_LENGTH_M = 0.1815
"""Adult hand length, wrist crease to the tip of the middle finger, meters: the mean of the men's (189 mm) and
women's (174 mm) medians of British adults (Pheasant, Bodyspace, table "hand length")."""
PHALANX_FRACTIONS = (
    (0.251, 0.196, 0.158),
    (0.265, 0.143, 0.097),
    (0.277, 0.170, 0.108),
    (0.259, 0.165, 0.107),
    (0.206, 0.117, 0.093),
)
"""Segment lengths over hand length (Buchholz et al. 1992): thumb metacarpal, proximal and distal phalanx; then
proximal, middle and distal phalanx of the index, middle, ring and little finger (the distal one to the tip)."""
PALM_LENGTH_M = 0.101
"""Adult palm length, distal wrist crease to the middle finger's proximal crease, meters: the mean of the men's
(107 mm) and women's (95 mm) medians of British adults (Pheasant, Bodyspace, table "palm length")."""
MCP_TO_CREASE_M = 0.010
"""The middle MCP joint centre to the finger's proximal crease, less how far MediaPipe's wrist keypoint lies
proximal of the wrist crease (near the radiocarpal joint), meters: the wrist keypoint to the middle MCP is the palm
length less this (9.1 cm; the palm prior the extractor has used since its first version, which the issue-10 hand
from another renderer matched within 1.5%)."""
MIDDLE_MCP_Y = (PALM_LENGTH_M - MCP_TO_CREASE_M) / HAND_LENGTH_M
"""Wrist keypoint to middle MCP over hand length."""
THUMB_CMC = (0.11, 0.13, 0.04)
"""The thumb's CMC (trapeziometacarpal) joint in H over hand length (2.0 cm radial, 2.4 cm distal, 0.7 cm volar
of the wrist keypoint): an estimate from hand anatomy (the trapezium sits at the base of the thenar eminence),
not a survey figure."""
THUMB_REST = ((0.60, 0.80, 0.0), (-0.55, 0.41, 0.73))
"""The thumb chain's rest axes in H: y along the metacarpal (37 deg radial of the fingers, in the palm's plane),
z its flexion side (across the palm, volar). An estimate of the resting thumb, not a survey figure."""
DIP_PER_PIP = 2.0 / 3.0
"""The DIP joint's flexion per radian of PIP flexion: the coupling of the two joints in free motion (Rijpkema and
Girard, "Computer animation of knowledge-based human grasping", SIGGRAPH 1991)."""

ANGLES = 16
"""Joint angles per hand: thumb (CMC abduction, CMC flexion, MCP, IP), then per finger (abduction, MCP, PIP)."""
_D = np.pi / 180.0
LOWER = np.array([-30 * _D, -20 * _D, -20 * _D, -20 * _D] + [-20 * _D, -20 * _D, 0.0] * 4)
"""Lower joint limits, radians, in ANGLES order: the fingers' MCPs hyperextend by 20 deg at most, PIPs not at
all; the thumb's CMC flexion may go 20 deg the other way (its extension)."""
UPPER = np.array([40 * _D, 60 * _D, 50 * _D, 80 * _D] + [20 * _D, 90 * _D, 100 * _D] * 4)
"""Upper joint limits, radians (AAOS ranges, above); the thumb's CMC flexion to 60 deg across the palm."""
REST = np.array([0.0, 0.2, 0.1, 0.1] + [0.0, 0.15, 0.2] * 4)
"""A relaxed, slightly curled hand, radians: the fit's starting point and the weak prior's centre."""

SKIN_DEPTH_M = np.array([0.020] + [0.014, 0.011, 0.010, 0.009] + [0.011, 0.009, 0.008, 0.007] * 4)
"""How far each keypoint's joint centre lies beneath the skin, meters, for the adult hand (HAND_LENGTH_M): half the
thickness of the wrist (4 cm), the thenar eminence and the thumb, the palm at the knuckles (2.2 cm) and the finger
segments (1.8 to 1.4 cm); the radii of the hand's surface capsules (BONES)."""
BONES = (
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 4),
    (0, 5),
    (5, 6),
    (6, 7),
    (7, 8),
    (0, 9),
    (9, 10),
    (10, 11),
    (11, 12),
    (0, 13),
    (13, 14),
    (14, 15),
    (15, 16),
    (0, 17),
    (17, 18),
    (18, 19),
    (19, 20),
    (5, 9),
    (9, 13),
    (13, 17),
    (1, 5),
    (2, 5),
)
"""Keypoint pairs whose capsules (radii SKIN_DEPTH_M at the ends) make the hand's surface: every segment, the
metacarpals and the web between thumb and index."""


def _bases() -> np.ndarray:
    """(5, 3) chain bases in H over hand length: thumb CMC, then the index to little finger MCPs, evenly spaced
    across the knuckles and receding toward the little finger (lifting_constants)."""
    spacing = (HAND_BREADTH_M - 2 * KNUCKLE_INSET_M) / 3 / HAND_LENGTH_M
    x = spacing * np.array([1.5, 0.5, -0.5, -1.5])
    y = MIDDLE_MCP_Y - np.array(MCP_RECESSION_M) / HAND_LENGTH_M
    return np.concatenate([np.array([THUMB_CMC]), np.stack([x, y, np.zeros(4)], axis=1)])


def _rest_frames() -> np.ndarray:
    """(5, 3, 3) each chain's rest frame in H (columns x, y, z): the fingers along +y flexing toward +z."""
    y, z = (np.array(v) / np.linalg.norm(v) for v in THUMB_REST)
    z = z - np.dot(z, y) * y
    z /= np.linalg.norm(z)
    thumb = np.stack([np.cross(y, z), y, z], axis=1)
    return np.concatenate([thumb[None], np.repeat(np.eye(3)[None], 4, axis=0)])


BASES = _bases()
REST_FRAMES = _rest_frames()
LENGTHS = np.array(PHALANX_FRACTIONS)
CHAIN_ANGLES = np.array([[0, 1, 2, 3], [4, 5, 6, 6], [7, 8, 9, 9], [10, 11, 12, 12], [13, 14, 15, 15]])
"""Per chain, the indices in ANGLES of (abduction, joint 1, joint 2, joint 3) (a finger's DIP reads its PIP)."""
JOINT3_FACTOR = np.array([1.0, DIP_PER_PIP, DIP_PER_PIP, DIP_PER_PIP, DIP_PER_PIP])


_REST_FRAMES_T = np.ascontiguousarray(REST_FRAMES.transpose(0, 2, 1))
_FLEXION_FACTORS = np.array([[1.0, 1.0, f] for f in JOINT3_FACTOR])


def keypoints(angles: np.ndarray, hand_length_m: float = HAND_LENGTH_M, left: bool = False) -> np.ndarray:
    """(..., 21, 3) keypoints in H, meters, MediaPipe order, for joint angles (..., ANGLES) in radians."""
    flat = np.asarray(angles, dtype=float).reshape(-1, ANGLES)
    a = flat[:, CHAIN_ANGLES]
    flexion = np.cumsum(a[..., 1:] * _FLEXION_FACTORS, axis=-1)
    sa, ca = np.sin(a[..., :1]), np.cos(a[..., :1])
    sf, cf = np.sin(flexion), np.cos(flexion)
    local = np.stack([-sa * cf, ca * cf, sf], axis=-1)
    # (M, 5 chains, 3 segments, 3): each segment's direction in H, times its length; chained from the base.
    segments = (local @ _REST_FRAMES_T) * LENGTHS[..., None]
    joints = BASES[:, None, :] + np.cumsum(segments, axis=-2)
    chains = np.concatenate([np.broadcast_to(BASES[:, None, :], (len(flat), 5, 1, 3)), joints], axis=2)
    out = np.concatenate([np.zeros((len(flat), 1, 3)), chains.reshape(len(flat), 20, 3)], axis=1)
    out *= hand_length_m
    if left:
        out[..., 0] *= -1.0
    return out.reshape(*np.shape(angles)[:-1], 21, 3)
