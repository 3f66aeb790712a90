"""The guidance objective: sum_i w_i L_i + beta L_proximity, from a Constraints, over a batch.

Works on numpy arrays and torch tensors alike (the terms are written once, in terms.py)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from . import terms as T
from .constraints import Constraints

Array = Any


@dataclass(frozen=True)
class Candidates:
    """What the objective looks at, for B samples."""

    q: Array                   # (B, T, 33) radians, metres
    contacts: Array            # (B, T, C, 3) foot points, metres
    activations: Array         # (B, T, 80)
    latents: Array | None = None   # (B, L, D), for the proximity term


class Objective:
    def __init__(self, constraints: Constraints, bank: Array | None = None,
                 target: Array | None = None, likeness_weight: float = 0.0) -> None:
        self.constraints = constraints
        self.bank = bank            # (N, L, D) latents to stay near (training data or athlete)
        self.target = target        # (R, T, 33) motions to stay like (coaching: the athlete's reps)
        self.weights = constraints.weights | {"likeness": likeness_weight}

    def terms(self, c: Candidates) -> dict[str, Array]:
        """Every term with a non-zero weight, each (B,), before weighting."""
        k, w = self.constraints, self.weights
        out: dict[str, Array] = {}
        if w["tilt"]:
            out["tilt"] = T.tilt(c.q, c.activations, k.tilt_band_deg, k.muscle)
        if w["asymmetry"]:
            out["asymmetry"] = T.asymmetry(c.q)
        if w["angular_velocity"]:
            out["angular_velocity"] = T.angular_velocity(c.q)
        if w["com_velocity"]:
            out["com_velocity"] = T.com_velocity(c.q)
        if w["com_acceleration"]:
            out["com_acceleration"] = T.com_acceleration(c.q)
        if w["sliding"]:
            out["sliding"] = T.sliding(c.contacts)
        if w["muscle_activation"]:
            out["muscle_activation"] = T.muscle_activation(c.activations, k.activation_band, k.muscle)
        if w["depth"] and k.depth_min_deg is not None:
            out["depth"] = T.depth(c.q, k.depth_min_deg)
        if w["proximity"] and self.bank is not None and c.latents is not None:
            out["proximity"] = T.proximity(c.latents, self.bank)
        if w["likeness"] and self.target is not None:
            out["likeness"] = T.likeness(c.q, self.target)
        return out

    def total(self, values: dict[str, Array]) -> Array:
        """(B,) weighted sum of the terms."""
        weights = self.weights
        names = list(values)
        total = weights[names[0]] * values[names[0]]
        for name in names[1:]:
            total = total + weights[name] * values[name]
        return total

    def __call__(self, c: Candidates) -> Array:
        return self.total(self.terms(c))

    def met(self, c: Candidates) -> dict[str, np.ndarray]:
        """Whether each constraint holds, per sample (numpy booleans)."""
        k = self.constraints
        peak = np.asarray(T.peak_activation(c.activations, k.muscle))
        tilt = np.asarray(T.pelvis_tilt_at_peak_deg(c.q, c.activations, k.muscle))
        low, high = k.activation_band
        out = {
            "activation_band": np.all((peak >= low) & (peak <= high), axis=1),
            "tilt_band": (tilt >= k.tilt_band_deg[0]) & (tilt <= k.tilt_band_deg[1]),
        }
        if k.depth_min_deg is not None:
            out["depth"] = np.asarray(T.knee_depth_deg(c.q)) >= k.depth_min_deg
        if k.asymmetry_max_deg is not None:
            out["asymmetry"] = np.sqrt(np.asarray(T.asymmetry(c.q))) <= k.asymmetry_max_deg
        return out
