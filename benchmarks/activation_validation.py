"""Validate the static-optimisation activations (the opensim extra; ~10 minutes on 2 cores).

1. One rep: static optimisation (muscle physiology on and off) against MocoInverse.
2. nimble_subject4's squat reps: activations with measured force plates (the dataset's) against
   activations with estimated ground reaction forces, per key muscle.
3. Residual and reserve magnitudes of every rep of the dataset, flagged reps listed.

    python benchmarks/activation_validation.py --dataset cache/dataset \
        --generic-model ../shared/data/models/LaiUhlrich2022.osim

Writes benchmarks/results/activation_validation.json and .md.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from bige.runtime.coordinates import MUSCLES
from bige.training.activations import (
    PAD_S,
    RepJob,
    lowpass_motion,
    plan,
    read_activations,
    run_job,
)

RESULTS = Path(__file__).resolve().parent / "results"
KEY_MUSCLES = ("vasmed", "vaslat", "vasint", "soleus", "gasmed", "gaslat", "glmax1", "glmax2",
               "glmax3", "glmed1", "glmed2", "glmed3")


def moco_check(job: RepJob, mesh_interval: float = 0.02, tolerance: float = 1e-2) -> dict:
    """Static optimisation (physiology on/off) vs MocoInverse on one rep."""
    import opensim

    from bige.runtime.motion_io import read_motion
    from bige.training.activations import _forces_for
    from bige.training.static_optimization import moco_inverse, static_optimization

    opensim.Logger.setLevelString("error")
    trial = lowpass_motion(read_motion(job.source))
    motion = trial.between(job.start - PAD_S, job.end + PAD_S).with_(extras={})
    forces, source = _forces_for(job, trial, motion)
    stamps, moco, moco_s = moco_inverse(motion, Path(job.model), forces, mesh_interval, tolerance)
    out = {"rep": job.key, "grf": source, "moco_seconds": round(moco_s, 1),
           "mesh_interval_s": mesh_interval, "convergence_tolerance": tolerance}
    inside = (stamps >= job.start) & (stamps <= job.end)
    for physiology in (True, False):
        so = static_optimization(motion, Path(job.model), forces, use_muscle_physiology=physiology)
        at = np.column_stack([np.interp(stamps, so.time, a) for a in so.activations.T])
        per = {}
        for muscle in ("vasmed_r", "vasmed_l", "vaslat_r", "vasint_r", "soleus_r", "glmax1_r"):
            k = MUSCLES.index(muscle)
            a, b = at[inside, k], moco[inside, k]
            per[muscle] = {"max_abs_diff": round(float(np.abs(a - b).max()), 3),
                           "peak_so": round(float(a.max()), 3), "peak_moco": round(float(b.max()), 3),
                           "r": round(float(np.corrcoef(a, b)[0, 1]), 3)}
        out["physiology_on" if physiology else "physiology_off"] = per
        out[f"so_seconds_{'on' if physiology else 'off'}"] = round(so.seconds, 1)
    return out


def grf_check(dataset: Path, generic: Path, scratch: Path) -> dict:
    """nimble_subject4: measured-GRF activations (dataset cache) vs estimated-GRF ones."""
    every = plan(dataset, generic, include_done=True, measured_grf=False)   # estimated GRFs only
    jobs = [j for j in every if j.key.startswith("nimble_subject4")]
    scratch.mkdir(parents=True, exist_ok=True)
    todo = [j for j in jobs if not (scratch / f"{j.key}.json").exists()]
    with ProcessPoolExecutor(2) as pool:
        list(pool.map(run_job, todo, [scratch] * len(todo)))
    measured = np.stack([read_activations(dataset / "activations" / f"{j.key}.sto") for j in jobs])
    estimated = np.stack([read_activations(scratch / f"{j.key}.sto") for j in jobs])
    result = {"reps": len(jobs)}
    for muscle in KEY_MUSCLES:
        for side in "rl":
            k = MUSCLES.index(f"{muscle}_{side}")
            a, b = measured[..., k], estimated[..., k]
            result[f"{muscle}_{side}"] = {
                "mean_abs_diff": round(float(np.abs(a - b).mean()), 3),
                "peak_diff_mean": round(float((b.max(1) - a.max(1)).mean()), 3),
                "r": round(float(np.corrcoef(a.ravel(), b.ravel())[0, 1]), 3)}
    return result


def residual_table(dataset: Path) -> dict:
    rows = [json.loads(p.read_text()) for p in sorted((dataset / "activations").glob("*.json"))]
    keep = ("key", "grf", "seconds", "frames", "peak_residual_force_n", "peak_residual_moment_nm",
            "peak_reserve_nm", "flagged")
    return {"reps": [{k: r[k] for k in keep} for r in rows],
            "flagged": [r["key"] for r in rows if r["flagged"]],
            "seconds_per_frame": round(sum(r["seconds"] for r in rows) / sum(r["frames"] for r in rows), 3)}


def markdown(report: dict) -> str:
    lines = ["# Activation validation", ""]
    m = report.get("moco")
    if m is None:
        lines += ["## Static optimisation vs MocoInverse", "",
                  "Not measured yet (run with --parts moco).", ""]
    else:
        lines += [f"## Static optimisation vs MocoInverse ({m['rep']}, GRF {m['grf']})", "",
                  f"MocoInverse {m['moco_seconds']} s; static optimisation {m['so_seconds_on']} s "
                  f"(physiology on), {m['so_seconds_off']} s (off).", "",
                  "| muscle | setting | max abs diff | peak SO | peak Moco | r |",
                  "|---|---|---|---|---|---|"]
        for setting in ("physiology_on", "physiology_off"):
            for muscle, v in m[setting].items():
                lines.append(f"| {muscle} | {setting} | {v['max_abs_diff']} | {v['peak_so']} | "
                             f"{v['peak_moco']} | {v['r']} |")
    g = report["grf"]
    lines += ["", f"## Measured vs estimated GRF (nimble_subject4, {g['reps']} reps, physiology off)", "",
              "| muscle | mean abs diff | peak diff (est - meas) | r |", "|---|---|---|---|"]
    for muscle, v in g.items():
        if muscle != "reps":
            lines.append(f"| {muscle} | {v['mean_abs_diff']} | {v['peak_diff_mean']} | {v['r']} |")
    r = report["residuals"]
    lines += ["", f"## Residuals and reserves per rep ({len(r['reps'])} reps, "
              f"{r['seconds_per_frame']} s per frame)", "",
              "| rep | GRF | residual force N | residual moment N m | reserve N m | flagged |",
              "|---|---|---|---|---|---|"]
    for row in r["reps"]:
        lines.append(f"| {row['key']} | {row['grf']} | {row['peak_residual_force_n']} | "
                     f"{row['peak_residual_moment_nm']} | {row['peak_reserve_nm']} | "
                     f"{'yes' if row['flagged'] else ''} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, default=Path("cache/dataset"))
    parser.add_argument("--generic-model", type=Path,
                        default=Path("../shared/data/models/LaiUhlrich2022.osim"))
    parser.add_argument("--parts", default="moco,grf,residuals",
                        help="which parts to run (results of earlier runs are kept)")
    parser.add_argument("--mesh-interval", type=float, default=0.02, help="MocoInverse mesh (s)")
    parser.add_argument("--moco-tolerance", type=float, default=1e-2, help="Ipopt convergence tolerance")
    args = parser.parse_args()
    parts = set(args.parts.split(","))
    RESULTS.mkdir(exist_ok=True)
    target = RESULTS / "activation_validation.json"
    report = json.loads(target.read_text()) if target.exists() else {}
    if "moco" in parts:
        every = plan(args.dataset, args.generic_model, include_done=True, measured_grf=False)
        first = [j for j in every if j.key.startswith("opencap-processing_squat")][0]
        report["moco"] = moco_check(first, args.mesh_interval, args.moco_tolerance)
    if "grf" in parts:
        report["grf"] = grf_check(args.dataset, args.generic_model, Path("cache/validation_estimated_grf"))
    if "residuals" in parts:
        report["residuals"] = residual_table(args.dataset)
    target.write_text(json.dumps(report, indent=1) + "\n")
    if {"grf", "residuals"} <= set(report):
        (RESULTS / "activation_validation.md").write_text(markdown(report))
        print(markdown(report))


if __name__ == "__main__":
    main()
