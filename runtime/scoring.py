"""Score an athlete's own squat against constraints: segment, bring each rep to the bundle's
frames, predict activations with the surrogate, and evaluate every term and constraint."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import terms as T
from .bundle import Bundle
from .constraints import Constraints
from .coordinates import to_origin
from .generate import table3_per_sample
from .motion_io import read_motion
from .objective import Candidates, Objective
from .segment import find_reps


def score_motion(path: Path, constraints: Constraints, bundle: Path | None = None,
                 in_degrees: bool | None = None) -> dict:
    motion = read_motion(path, in_degrees=in_degrees)
    b = Bundle.open(bundle)
    reps = find_reps(motion)
    spans = [(r.start, r.end) for r in reps] or [(motion.time[0], motion.time[-1])]
    qs, durations = [], []
    for start, end in spans:
        part = motion.between(start, end).resample_frames(b.frames)
        qs.append(to_origin(part.q)[0])
        durations.append(end - start)
    q = np.stack(qs)
    x = b.normalise(q)
    activations = b.activations(x).astype(np.float64)
    contacts = b.fk(q).contact_points
    latents = b.encode(q)
    objective = Objective(constraints, bank=b.bank)
    c = Candidates(q, contacts, activations, latents)
    values = objective.terms(c)
    total = objective.total(values)
    met = objective.met(c)
    peaks = np.asarray(T.peak_activation(activations, constraints.muscle))
    out = []
    for i, (start, end) in enumerate(spans):
        row = table3_per_sample(q[i : i + 1], activations[i : i + 1], durations[i],
                                constraints.activation_band, constraints.muscle)[0]
        out.append({
            "rep": i + 1, "start": round(float(start), 3), "end": round(float(end), 3),
            "objective": float(total[i]), "terms": {k: float(v[i]) for k, v in values.items()},
            "met": {k: bool(v[i]) for k, v in met.items()},
            "peak_activation": [round(float(p), 3) for p in peaks[i]],
            "knee_depth_deg": round(float(T.knee_depth_deg(q[i : i + 1])[0]), 1),
            "table3": row,
        })
    return {"file": str(path), "constraints": constraints.name, "reps": out}
