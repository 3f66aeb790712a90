"""The guidance terms of the BIGE paper (its Table 1), each written once.

Every term maps a batch to one value per sample, shape (B,), and works unchanged on numpy arrays
(the CPU runtime's gradient-free search and the metrics) and on torch tensors (the gradient
guidance of the training side): the few operations that differ go through `_ops` below.

Inputs: q (B, T, 33) coordinates in radians and metres; contacts (B, T, C, 3) foot points in the
ground frame (metres); activations (B, T, 80); latents (B, L, D) with a bank (N, L, D).

Units follow the paper's data: angles in degrees, translations in metres, per-frame differences
(the paper's frames were 60 fps; ours are 100 per rep, about 60 fps for a 1.7 s rep). The weights
of the supplementary's Table 3 were tuned for those units.

Where the paper and the authors' code disagree (REFERENCE §1, §3) we follow the paper:
- tilt: the paper encourages pelvis tilt at the moment of peak activation; the code penalised the
  mean tilt squared (discouraging it). Here: a squared hinge keeping the pelvis tilt at the frame
  of each sample's own peak vastus medialis activation inside a band (degrees).
- the muscle activation constraint is a hinge on each side's peak activation, outside [low, high].
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .coordinates import INDEX, IS_ROTATION, MUSCLES

Array = Any  # numpy.ndarray or torch.Tensor

_PAIRS = [(INDEX[f"{c}_l"], INDEX[f"{c}_r"]) for c in ("hip_flexion", "knee_angle", "ankle_angle")]
_ROTATIONS = [i for i, r in enumerate(IS_ROTATION) if r]
_TRANSLATION = [INDEX["pelvis_tx"], INDEX["pelvis_ty"], INDEX["pelvis_tz"]]
_DEG = float(np.degrees(1.0))


class _ops:
    """The operations numpy and torch spell differently."""

    @staticmethod
    def is_numpy(x: Array) -> bool:
        return isinstance(x, np.ndarray)

    @staticmethod
    def amax(x: Array, axis: int) -> Array:
        return x.max(axis=axis) if _ops.is_numpy(x) else x.amax(dim=axis)

    @staticmethod
    def argmax(x: Array, axis: int) -> Array:
        return x.argmax(axis=axis) if _ops.is_numpy(x) else x.argmax(dim=axis)

    @staticmethod
    def argmin(x: Array, axis: int) -> Array:
        return x.argmin(axis=axis) if _ops.is_numpy(x) else x.argmin(dim=axis)

    @staticmethod
    def relu(x: Array) -> Array:
        return np.maximum(x, 0.0) if _ops.is_numpy(x) else x.clamp(min=0.0)

    @staticmethod
    def take(x: Array, index: Array, axis: int) -> Array:
        """x[..., index, ...] per sample along `axis` (index has x's shape without `axis`)."""
        if _ops.is_numpy(x):
            return np.take_along_axis(x, np.expand_dims(index, axis), axis).squeeze(axis)
        return x.gather(axis, index.unsqueeze(axis)).squeeze(axis)

    @staticmethod
    def mean(x: Array, axes: tuple[int, ...]) -> Array:
        return x.mean(axis=axes) if _ops.is_numpy(x) else x.mean(dim=axes)


def vasti_peak_frame(activations: Array, muscle: str = "vasmed") -> Array:
    """(B,) frame of each sample's peak activation of `muscle` (mean of both sides)."""
    right, left = MUSCLES.index(f"{muscle}_r"), MUSCLES.index(f"{muscle}_l")
    both = (activations[..., right] + activations[..., left]) / 2
    return _ops.argmax(both, 1)


def pelvis_tilt_at_peak_deg(q: Array, activations: Array, muscle: str = "vasmed") -> Array:
    """(B,) pelvis tilt in degrees at each sample's own frame of peak activation."""
    frame = vasti_peak_frame(activations, muscle)
    return _ops.take(q[..., INDEX["pelvis_tilt"]], frame, 1) * _DEG


def tilt(q: Array, activations: Array, band_deg: tuple[float, float], muscle: str = "vasmed") -> Array:
    """L_tilt: squared hinge (degrees^2) of the tilt at peak activation outside the band."""
    value = pelvis_tilt_at_peak_deg(q, activations, muscle)
    return _ops.relu(band_deg[0] - value) ** 2 + _ops.relu(value - band_deg[1]) ** 2


def asymmetry(q: Array) -> Array:
    """L_asymm: mean squared left-right difference of hip, knee and ankle flexion (degrees^2)."""
    left = q[..., [p[0] for p in _PAIRS]]
    right = q[..., [p[1] for p in _PAIRS]]
    return _ops.mean(((left - right) * _DEG) ** 2, (1, 2))


def angular_velocity(q: Array) -> Array:
    """L_omega: mean squared frame-to-frame change of every joint angle (degrees^2)."""
    angles = q[..., _ROTATIONS] * _DEG
    return _ops.mean((angles[:, 1:] - angles[:, :-1]) ** 2, (1, 2))


def com_velocity(q: Array) -> Array:
    """L_vCOM: mean squared frame-to-frame change of the pelvis translation (m^2)."""
    p = q[..., _TRANSLATION]
    return _ops.mean(((p[:, 1:] - p[:, :-1]) ** 2).sum(-1), (1,))


def com_acceleration(q: Array) -> Array:
    """L_aCOM: mean squared discrete Laplacian of the pelvis translation (m^2)."""
    p = q[..., _TRANSLATION]
    return _ops.mean(((p[:, 2:] - 2 * p[:, 1:-1] + p[:, :-2]) ** 2).sum(-1), (1,))


def sliding(contacts: Array) -> Array:
    """L_slide: mean squared horizontal displacement (m^2) of each frame's lowest foot point to
    the next frame."""
    lowest = _ops.argmin(contacts[:, :-1, :, 1], 2)                   # (B, T-1)

    def moved(axis: int) -> Array:
        return (_ops.take(contacts[:, 1:, :, axis], lowest, 2)
                - _ops.take(contacts[:, :-1, :, axis], lowest, 2))

    return _ops.mean(moved(0) ** 2 + moved(2) ** 2, (1,))


def peak_activation(activations: Array, muscle: str = "vasmed") -> Array:
    """(B, 2) peak over the frames of the right and left `muscle`."""
    right = _ops.amax(activations[..., MUSCLES.index(f"{muscle}_r")], 1)
    left = _ops.amax(activations[..., MUSCLES.index(f"{muscle}_l")], 1)
    if _ops.is_numpy(activations):
        return np.stack([right, left], axis=-1)
    import torch

    return torch.stack([right, left], dim=-1)


def muscle_activation(activations: Array, band: tuple[float, float], muscle: str = "vasmed") -> Array:
    """L_MAC: hinge of each side's peak activation outside [low, high], mean of both sides."""
    peak = peak_activation(activations, muscle)
    return _ops.mean(_ops.relu(band[0] - peak) + _ops.relu(peak - band[1]), (1,))


def knee_depth_deg(q: Array) -> Array:
    """(B,) deepest knee flexion (larger of the sides) in degrees."""
    knees = q[..., [INDEX["knee_angle_r"], INDEX["knee_angle_l"]]] * _DEG
    return _ops.amax(_ops.amax(knees, 2), 1)


def depth(q: Array, minimum_deg: float) -> Array:
    """Squared hinge (degrees^2) when the squat is shallower than `minimum_deg` of knee flexion."""
    return _ops.relu(minimum_deg - knee_depth_deg(q)) ** 2


def proximity(latents: Array, bank: Array) -> Array:
    """beta L_proximity: mean squared distance of each sample's latents (B, L, D) to the nearest
    of the bank's (N, L, D). Expanded as |z|^2 + |b|^2 - 2 z.b so it is one matrix product."""
    z = latents.reshape(latents.shape[0], -1)
    b = bank.reshape(bank.shape[0], -1)
    size = z.shape[1]
    distance = ((z**2).sum(-1)[:, None] + (b**2).sum(-1)[None, :] - 2 * (z @ b.T)) / size
    if _ops.is_numpy(latents):
        return np.maximum(distance.min(axis=1), 0.0)
    return distance.amin(dim=1).clamp(min=0.0)


# Metres of joint displacement per radian of a coordinate: about a thigh's length. Turns a
# coordinate difference into roughly the distance the joints it moves travel.
SEGMENT_M = 0.45
LIKENESS_SCALE = np.array([SEGMENT_M if r else 1.0 for r in IS_ROTATION])


def likeness(q: Array, target: Array) -> Array:
    """Coaching's pull toward the athlete: mean squared coordinate difference (m^2, rotations
    scaled by SEGMENT_M) of each sample (B, T, 33) to the nearest of the target motions (R, T, 33).
    A cheap stand-in, inside the search, for the FK joint-position distance coaching reports."""
    scale = LIKENESS_SCALE if _ops.is_numpy(q) else q.new_tensor(LIKENESS_SCALE)
    d = (q[:, None] - target[None]) * scale                         # (B, R, T, 33)
    per_target = _ops.mean(d**2, (2, 3))
    return per_target.min(axis=1) if _ops.is_numpy(q) else per_target.amin(dim=1)
