"""Score an athlete's own squat against constraints: segment, bring each rep to the bundle's
frames, predict activations with the surrogate, and evaluate every term and constraint."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import terms as T
from .bundle import Bundle
from .constraints import Constraints
from .coordinates import INDEX
from .generate import table3_per_sample
from .kinematics import forward_kinematics
from .motion_io import read_motion
from .objective import Candidates, Objective
from .segment import find_reps, rep_kinematics
from .skeleton import Skeleton


def score_reps(b: Bundle, q: np.ndarray, durations: list[float], constraints: Constraints,
               skeleton: Skeleton | None = None) -> list[dict]:
    """Every term, constraint and Table 3 figure of each of the motions q (R, frames, 33)."""
    activations = b.activations(b.normalise(q)).astype(np.float64)
    contacts = forward_kinematics(skeleton or b.skeleton, q).contact_points
    latents = b.encode(q)
    objective = Objective(constraints, bank=b.bank)
    c = Candidates(q, contacts, activations, latents)
    values = objective.terms(c)
    total = objective.total(values)
    met = objective.met(c)
    peaks = np.asarray(T.peak_activation(activations, constraints.muscle))
    tilt = np.asarray(T.pelvis_tilt_at_peak_deg(q, activations, constraints.muscle))
    hips = np.degrees(q[..., [INDEX["hip_flexion_r"], INDEX["hip_flexion_l"]]]).max(axis=(1, 2))
    out = []
    for i in range(len(q)):
        row = table3_per_sample(q[i : i + 1], activations[i : i + 1], durations[i],
                                constraints.activation_band, constraints.muscle)[0]
        out.append({
            "objective": float(total[i]), "terms": {k: float(v[i]) for k, v in values.items()},
            "met": {k: bool(v[i]) for k, v in met.items()},
            "peak_activation": [round(float(p), 3) for p in peaks[i]],
            "knee_depth_deg": round(float(T.knee_depth_deg(q[i : i + 1])[0]), 1),
            "hip_depth_deg": round(float(hips[i]), 1),
            "tilt_at_peak_deg": round(float(tilt[i]), 1),
            "table3": row,
        })
    return out


def score_motion(path: Path, constraints: Constraints, bundle: Path | None = None,
                 in_degrees: bool | None = None) -> dict:
    motion = read_motion(path, in_degrees=in_degrees)
    b = Bundle.open(bundle)
    reps = find_reps(motion)
    spans = [(r.start, r.end) for r in reps] or [(float(motion.time[0]), float(motion.time[-1]))]
    q, _ = rep_kinematics(motion, spans, b.frames)
    scores = score_reps(b, q, [e - s for s, e in spans], constraints)
    out = [{"rep": i + 1, "start": round(float(s), 3), "end": round(float(e), 3), **row}
           for i, ((s, e), row) in enumerate(zip(spans, scores, strict=True))]
    return {"file": str(path), "constraints": constraints.name, "reps": out}
