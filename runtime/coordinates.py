"""The Lai-Arnold model's coordinates and muscles: names, order, units, ranges and mirroring.

Everything in bige that holds joint kinematics uses COORDINATES' order (the model's own order,
right leg before left), radians for rotations and metres for translations.
"""

from __future__ import annotations

import numpy as np

_LEG = ("hip_flexion", "hip_adduction", "hip_rotation", "knee_angle", "ankle_angle",
        "subtalar_angle", "mtp_angle")
_ARM = ("arm_flex", "arm_add", "arm_rot", "elbow_flex", "pro_sup")

# The 33 independent coordinates of LaiUhlrich2022 / LaiArnoldModified2017, in model order.
COORDINATES: tuple[str, ...] = (
    ("pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_ty", "pelvis_tz")
    + tuple(f"{c}_r" for c in _LEG)
    + tuple(f"{c}_l" for c in _LEG)
    + ("lumbar_extension", "lumbar_bending", "lumbar_rotation")
    + tuple(f"{c}_r" for c in _ARM)
    + tuple(f"{c}_l" for c in _ARM)
)
INDEX: dict[str, int] = {name: i for i, name in enumerate(COORDINATES)}

# Patella coordinates: coupled to the knee angle with slope 1 (a CoordinateCouplerConstraint).
BETA: dict[str, str] = {"knee_angle_r_beta": "knee_angle_r", "knee_angle_l_beta": "knee_angle_l"}

# The 35 columns OpenSim writes, in model order: each beta right after its knee.
COLUMNS_35: tuple[str, ...] = tuple(
    name for c in COORDINATES for name in ((c, f"{c}_beta") if c.startswith("knee_angle") else (c,))
)

TRANSLATIONS: frozenset[str] = frozenset({"pelvis_tx", "pelvis_ty", "pelvis_tz"})
IS_ROTATION: np.ndarray = np.array([c not in TRANSLATIONS for c in COORDINATES])

# Coordinate ranges of LaiUhlrich2022.osim (radians) for the joints whose range is physiological;
# used only to tell degrees from radians in files that do not say.
RANGES: dict[str, tuple[float, float]] = {
    **{f"hip_flexion_{s}": (-0.5236, 2.0944) for s in "rl"},
    **{f"hip_adduction_{s}": (-0.8727, 0.5236) for s in "rl"},
    **{f"hip_rotation_{s}": (-0.6981, 0.6981) for s in "rl"},
    **{f"knee_angle_{s}": (0.0, 2.4435) for s in "rl"},
    **{f"ankle_angle_{s}": (-0.8727, 0.8727) for s in "rl"},
    **{f"subtalar_angle_{s}": (-0.6109, 0.6109) for s in "rl"},
    **{f"mtp_angle_{s}": (-0.7854, 0.5236) for s in "rl"},
    **{f"elbow_flex_{s}": (0.0, 2.618) for s in "rl"},
    **{f"pro_sup_{s}": (0.0, 2.09) for s in "rl"},
    "lumbar_extension": (-1.5708, 1.5708),
    "lumbar_bending": (-1.5708, 1.5708),
    "lumbar_rotation": (-1.5708, 1.5708),
}

_SIDED_MUSCLES = (
    "addbrev", "addlong", "addmagDist", "addmagIsch", "addmagMid", "addmagProx", "bflh", "bfsh",
    "edl", "ehl", "fdl", "fhl", "gaslat", "gasmed", "glmax1", "glmax2", "glmax3", "glmed1",
    "glmed2", "glmed3", "glmin1", "glmin2", "glmin3", "grac", "iliacus", "perbrev", "perlong",
    "piri", "psoas", "recfem", "sart", "semimem", "semiten", "soleus", "tfl", "tibant", "tibpost",
    "vasint", "vaslat", "vasmed",
)
# The model's 80 muscles, right side first (the model's order).
MUSCLES: tuple[str, ...] = tuple(f"{m}_r" for m in _SIDED_MUSCLES) + tuple(
    f"{m}_l" for m in _SIDED_MUSCLES
)

# Mirroring across the sagittal plane (the ground's x-y plane): left and right swap, and the
# coordinates that rotate about or translate along an axis in that plane change sign. The left
# leg's joint axes are already mirrored in the model, so sided coordinates swap without a sign flip.
_MIRROR_NEGATE = frozenset(
    {"pelvis_list", "pelvis_rotation", "pelvis_tz", "lumbar_bending", "lumbar_rotation"}
)


def _other_side(name: str) -> str:
    if name.endswith("_r"):
        return name[:-2] + "_l"
    if name.endswith("_l"):
        return name[:-2] + "_r"
    return name


MIRROR_PERMUTATION: np.ndarray = np.array([INDEX[_other_side(c)] for c in COORDINATES])
MIRROR_SIGN: np.ndarray = np.array([-1.0 if c in _MIRROR_NEGATE else 1.0 for c in COORDINATES])
MUSCLE_MIRROR_PERMUTATION: np.ndarray = np.array(
    [MUSCLES.index(_other_side(m)) for m in MUSCLES]
)


_HORIZONTAL = [INDEX["pelvis_tx"], INDEX["pelvis_tz"]]


def to_origin(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A copy of one motion's q (T, 33) moved so pelvis_tx and pelvis_tz start at zero (a rigid
    horizontal translation: the lab position removed), and the (tx, tz) that was removed."""
    offset = q[0, _HORIZONTAL].copy()
    moved = q.copy()
    moved[:, _HORIZONTAL] -= offset
    return moved, offset


def mirror_coordinates(q: np.ndarray) -> np.ndarray:
    """Reflect kinematics (..., 33) across the sagittal plane. Mirroring twice is the identity."""
    return q[..., MIRROR_PERMUTATION] * MIRROR_SIGN


def mirror_muscles(a: np.ndarray) -> np.ndarray:
    """Swap left and right muscle activations (..., 80)."""
    return a[..., MUSCLE_MIRROR_PERMUTATION]
