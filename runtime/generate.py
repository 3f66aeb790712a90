"""Write searched (or guided) samples: OpenSim-ready .mot files, activations, and scores.json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .constraints import Constraints
from .metrics import MotionSet, guidance_metrics
from .motion import Motion
from .motion_io import atomic_write_text, write_activations, write_motion


def table3_per_sample(q: np.ndarray, activations: np.ndarray, duration: float,
                      band: tuple[float, float], muscle: str) -> list[dict[str, float]]:
    """The corrected Table 3 figures of each sample on its own."""
    rows = []
    for i in range(len(q)):
        one = MotionSet(q[i : i + 1], np.array([duration]), activations[i : i + 1],
                        np.zeros((1, q.shape[1], 0, 3)), np.zeros((1, q.shape[1], 0, 3)), np.zeros(0))
        table = guidance_metrics(one, "corrected", band, muscle)
        rows.append({k: round(v["mean"], 4) for k, v in table.items()})
    return rows


def write_samples(out: Path, q: np.ndarray, activations: np.ndarray, duration: float,
                  constraints: Constraints, per_sample: list[dict], extra: dict) -> dict:
    """sample_000.mot ... (35 columns, OpenSim's header), sample_000_activations.sto, and
    scores.json. per_sample: for each sample its terms, objective, constraints met and trace."""
    out.mkdir(parents=True, exist_ok=True)
    time = np.linspace(0.0, duration, q.shape[1])
    table3 = table3_per_sample(q, activations, duration, constraints.activation_band, constraints.muscle)
    samples = []
    for i in range(len(q)):
        name = f"sample_{i:03d}"
        write_motion(Motion(time, q[i].astype(np.float64), name=name), out / f"{name}.mot")
        write_activations(out / f"{name}_activations.sto", time, activations[i])
        samples.append({"file": f"{name}.mot", "activations_file": f"{name}_activations.sto",
                        **per_sample[i], "table3": table3[i]})
    met_all = [all(s["met"].values()) for s in samples]
    scores = {
        "constraints": {"name": constraints.name, "muscle": constraints.muscle,
                        "activation_band": list(constraints.activation_band),
                        "tilt_band_deg": list(constraints.tilt_band_deg),
                        "depth_min_deg": constraints.depth_min_deg,
                        "asymmetry_max_deg": constraints.asymmetry_max_deg,
                        "weights": constraints.weights},
        "duration_s": duration,
        "frames": int(q.shape[1]),
        "summary": {
            "n": len(samples),
            "all_constraints_met": int(sum(met_all)),
            "activation_band_met": int(sum(s["met"]["activation_band"] for s in samples)),
            "objective_mean": float(np.mean([s["objective"] for s in samples])),
        },
        **extra,
        "samples": samples,
    }
    atomic_write_text(out / "scores.json", json.dumps(scores, indent=1) + "\n")
    return scores
