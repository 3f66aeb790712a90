"""The paper's evaluation: Table 2 (realism and floor) and Table 3 (guidance) metrics, numpy only.

Two variants of each (REFERENCE §3 says how the authors' code computes them):

- `paper`: as the authors computed them. Fidelity pools every value of every sample and DOF
  (degrees and metres mixed) into one Gaussian; diversity is the entropy of a 10-bin histogram of
  each sample's own values; floor metrics use body-frame origins as joints with the ground at the
  median per-frame minimum of each set, 1 cm tolerance; rates assume 60 fps; the pelvis tilt is
  averaged over a B x B grid (sample i's tilt at sample j's peak frame).
- `corrected`: per-DOF fidelity (degrees; pelvis translation in cm), diversity across samples
  (mean pairwise RMS distance, degrees), floor metrics on the foot points (contact-sphere
  bottoms) against one fixed ground (the reference set's), 5 mm tolerance and horizontal sliding
  (PhysDiff's definitions), each sample's true frame rate, the tilt at each sample's own peak.

Each figure is a mean with its standard deviation: across samples for per-sample metrics, across
DOFs for per-DOF fidelity, and over 50 bootstrap resamples of the samples for set-level figures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import terms as T
from .coordinates import INDEX, IS_ROTATION
from .skeleton import Skeleton

KEYS = ("fidelity", "diversity", "penetration_cm", "floating_cm", "sliding_m_s", "pelvis_tilt_deg",
        "asymmetry_deg", "omega_deg_s", "com_vel_m_s", "com_acc_m_s2", "constraint")
VARIANTS = ("paper", "corrected")
_TRANSLATION = [INDEX["pelvis_tx"], INDEX["pelvis_ty"], INDEX["pelvis_tz"]]
_OMEGA = [INDEX[f"{c}_{s}"] for c in ("hip_flexion", "knee_angle", "ankle_angle") for s in "rl"] + [
    INDEX["pelvis_tilt"]]


@dataclass(frozen=True)
class MotionSet:
    """Samples of equal length: q (N, T, 33) radians/metres, duration (N,) seconds, activations
    (N, T, 80), body origins (N, T, B, 3) and foot points (N, T, C, 3) from FK, and the foot
    spheres' radii (C,)."""

    q: np.ndarray
    duration: np.ndarray
    activations: np.ndarray
    body_origins: np.ndarray
    foot_points: np.ndarray
    foot_radius: np.ndarray

    @staticmethod
    def from_kinematics(q: np.ndarray, duration: np.ndarray, activations: np.ndarray,
                        skeleton: Skeleton) -> MotionSet:
        """The set for q (N, T, 33), with body origins and foot points from numpy FK."""
        from .kinematics import forward_kinematics

        q = np.asarray(q, dtype=np.float64)
        pose = forward_kinematics(skeleton, q)
        radius = np.array([c.radius for c in skeleton.contacts])
        return MotionSet(q, np.asarray(duration, dtype=np.float64),
                         np.asarray(activations, dtype=np.float64), pose.body_positions,
                         pose.contact_points, radius)

    @property
    def fps(self) -> np.ndarray:
        return (self.q.shape[1] - 1) / self.duration


def _display_units(q: np.ndarray) -> np.ndarray:
    """Angles in degrees and translations in cm: comparable magnitudes for per-DOF figures."""
    out = q.copy()
    out[..., IS_ROTATION] = np.degrees(out[..., IS_ROTATION])
    out[..., ~IS_ROTATION] *= 100.0
    return out


def _w2(a: np.ndarray, b: np.ndarray) -> float:
    return float((a.mean() - b.mean()) ** 2 + (a.std() - b.std()) ** 2)


def _stat(values: np.ndarray) -> dict[str, float]:
    values = np.asarray(values, dtype=np.float64)
    return {"mean": float(values.mean()), "std": float(values.std())}


def _bootstrap(fn, n: int, seed: int = 0, rounds: int = 50) -> dict[str, float]:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    full = fn(np.arange(n))
    draws = [fn(rng.integers(0, n, n)) for _ in range(rounds)]
    return {"mean": float(full), "std": float(np.std(draws))}


# ---------------------------------------------------------------- Table 2


def fidelity(ref: MotionSet, gen: MotionSet, variant: str) -> dict[str, float]:
    if variant == "paper":
        pooled_ref = _paper_units(ref.q).ravel()
        return _bootstrap(lambda i: _w2(pooled_ref, _paper_units(gen.q[i]).ravel()), len(gen.q))
    r, g = _display_units(ref.q), _display_units(gen.q)
    per_dof = np.array([_w2(r[..., k], g[..., k]) for k in range(r.shape[-1])])
    return _stat(per_dof)


def _paper_units(q: np.ndarray) -> np.ndarray:
    """The authors' data: angles in degrees, pelvis translation in metres."""
    out = q.copy()
    out[..., IS_ROTATION] = np.degrees(out[..., IS_ROTATION])
    return out


def diversity(gen: MotionSet, variant: str) -> dict[str, float]:
    if variant == "paper":
        values = []
        for sample in _paper_units(gen.q):
            counts, _ = np.histogram(sample, bins=10)
            p = counts[counts > 0] / counts.sum()
            values.append(-np.sum(p * np.log(p)))
        return _stat(np.array(values))
    x = _display_units(gen.q).reshape(len(gen.q), -1)
    n = len(x)
    if n < 2:
        return {"mean": 0.0, "std": 0.0}
    distances = [np.sqrt(np.mean((x[i] - x[j]) ** 2)) for i in range(n) for j in range(i + 1, n)]
    return _stat(np.array(distances))


def floor_metrics(gen: MotionSet, variant: str, ref: MotionSet | None = None) -> dict[str, dict]:
    """Penetration and floating (cm) and sliding (m/s) of the lowest joint / foot point."""
    if variant == "paper":
        points, tolerance, fps = gen.body_origins, 0.01, np.full(len(gen.q), 60.0)
        ground = float(np.median(points[..., 1].min(axis=2)))
    else:
        points, tolerance, fps = gen.foot_points.copy(), 0.005, gen.fps
        points[..., 1] -= gen.foot_radius
        source = ref if ref is not None else gen
        bottoms = source.foot_points[..., 1] - source.foot_radius
        ground = float(np.median(bottoms.min(axis=2)))
    height = points[..., 1] - ground                                   # (N, T, P)
    lowest = height.argmin(axis=2)                                     # (N, T)
    low = np.take_along_axis(height, lowest[..., None], 2)[..., 0]     # (N, T)
    penetration = np.where(-low > tolerance, -low, 0.0).mean(axis=1) * 100
    floating = np.where(low > tolerance, low, 0.0).mean(axis=1) * 100
    at = np.take_along_axis(points[:, :-1], lowest[:, :-1, None, None].repeat(3, -1), 2)[:, :, 0]
    nxt = np.take_along_axis(points[:, 1:], lowest[:, :-1, None, None].repeat(3, -1), 2)[:, :, 0]
    step = nxt - at
    moved = np.linalg.norm(step, axis=-1) if variant == "paper" else np.hypot(step[..., 0], step[..., 2])
    contact = np.abs(low[:, :-1]) <= tolerance
    sliding = np.array([(moved[i][contact[i]] * fps[i]).mean() if contact[i].any() else 0.0
                        for i in range(len(moved))])
    return {"penetration_cm": _stat(penetration), "floating_cm": _stat(floating),
            "sliding_m_s": _stat(sliding)}


# ---------------------------------------------------------------- Table 3


def guidance_metrics(gen: MotionSet, variant: str, band: tuple[float, float],
                     muscle: str = "vasmed") -> dict[str, dict]:
    fps = np.full(len(gen.q), 60.0) if variant == "paper" else gen.fps
    deg = np.degrees(gen.q)
    tilt = deg[..., INDEX["pelvis_tilt"]]                              # (N, T)
    peak_frame = np.asarray(T.vasti_peak_frame(gen.activations, muscle))
    if variant == "paper":   # the authors' indexing: every sample's tilt at every sample's peak
        tilt_at_peak = tilt[:, peak_frame].mean(axis=1)
    else:
        tilt_at_peak = tilt[np.arange(len(tilt)), peak_frame]
    pairs = [(INDEX[f"{c}_l"], INDEX[f"{c}_r"]) for c in ("hip_flexion", "knee_angle", "ankle_angle")]
    diff = np.stack([deg[..., left] - deg[..., right] for left, right in pairs], axis=-1)
    asymmetry = np.sqrt((diff**2).mean(axis=(1, 2)))
    rates = (deg[:, 1:, _OMEGA] - deg[:, :-1, _OMEGA]) * fps[:, None, None]
    omega = np.sqrt((rates**2).mean(axis=(1, 2)))
    p = gen.q[..., _TRANSLATION]
    velocity = np.linalg.norm(p[:, 1:] - p[:, :-1], axis=-1) * fps[:, None]
    acceleration = np.linalg.norm(p[:, 2:] - 2 * p[:, 1:-1] + p[:, :-2], axis=-1) * fps[:, None] ** 2
    peak = np.asarray(T.peak_activation(gen.activations, muscle)).mean(axis=1)
    hinge = np.maximum(band[0] - peak, 0) + np.maximum(peak - band[1], 0)
    return {
        "pelvis_tilt_deg": _stat(tilt_at_peak),
        "asymmetry_deg": _stat(asymmetry),
        "omega_deg_s": _stat(omega),
        "com_vel_m_s": _stat(np.sqrt((velocity**2).mean(axis=1))),
        "com_acc_m_s2": _stat(np.sqrt((acceleration**2).mean(axis=1))),
        "constraint": _stat(hinge),
    }


def evaluate(gen: MotionSet, ref: MotionSet, variant: str, band: tuple[float, float],
             muscle: str = "vasmed") -> dict[str, dict[str, float]]:
    """Every figure of Tables 2 and 3 for a generated set against a reference set."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    out = {"fidelity": fidelity(ref, gen, variant), "diversity": diversity(gen, variant)}
    out |= floor_metrics(gen, variant, ref)
    out |= guidance_metrics(gen, variant, band, muscle)
    return {k: out[k] for k in KEYS}


__all__ = ["KEYS", "VARIANTS", "MotionSet", "evaluate"]
