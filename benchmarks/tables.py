"""The paper's Tables 2 and 3 on our data: Reference (held-out real reps), VQ-VAE (unguided
samples), BIGE-gradient (Adam guidance, the paper's method), and BIGE-search (the CPU runtime,
when a bundle is given), for each of the paper's three vastus medialis bands, both variants.
A further row, Training reps (the training subjects' own real squats), shows how close to the
held-out subject real squats of other people come: the floor of what any generator of
training-like squats can reach in fidelity.

    python benchmarks/tables.py --models cache/models --dataset cache/dataset \
        [--bundle cache/bundle] [--iterations 3000] [--n 20]

Activations of every row, the reference included, are the surrogate's predictions, so the
constraint column compares like with like. Writes benchmarks/results/tables.md and tables.json.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from results_io import save

from bige.runtime.constraints import load_preset
from bige.runtime.metrics import KEYS, MotionSet, evaluate
from bige.runtime.skeleton import default_skeleton
from bige.training.dataset import load_dataset
from bige.training.guide import GuideConfig, Models, guide

BANDS = {"vasmed_015_025": (0.15, 0.25), "vasmed_025_035": (0.25, 0.35), "vasmed_035_045": (0.35, 0.45)}
TABLE3 = ("pelvis_tilt_deg", "asymmetry_deg", "omega_deg_s", "com_vel_m_s", "com_acc_m_s2", "constraint")


def motion_set(q: np.ndarray, duration: np.ndarray, activations: np.ndarray) -> MotionSet:
    return MotionSet.from_kinematics(q, duration, activations, default_skeleton())


def predict(models: Models, q: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return models.surrogate(torch.tensor(models.norm.apply(q))).numpy()


def in_band(activations: np.ndarray, band: tuple[float, float]) -> float:
    """Share of samples whose peak vastus medialis (both sides) lies in the band."""
    from bige.runtime import terms as T

    peak = np.asarray(T.peak_activation(activations))
    return float(np.mean(np.all((peak >= band[0]) & (peak <= band[1]), axis=1)))


def closer_columns(row: dict, baseline: dict, reference: dict) -> int:
    """Table 3 columns where `row` is closer to the reference than `baseline` (the constraint
    column: lower is better)."""
    count = 0
    for key in TABLE3:
        if key == "constraint":
            count += row[key]["mean"] < baseline[key]["mean"]
        else:
            count += abs(row[key]["mean"] - reference[key]["mean"]) < abs(
                baseline[key]["mean"] - reference[key]["mean"])
    return count


@dataclass
class Setting:
    """What every generated row is compared with, from the trained models and their dataset."""

    models: Models
    duration: float                 # seconds per generated sample: the training reps' median
    reference: MotionSet            # the held-out subject's real reps
    training_reps: MotionSet        # the training subjects' real squat reps (no mirrors)
    unguided: MotionSet             # n VQ-VAE samples without guidance (seed 0)
    holdout: list[str]


def setting(models_dir: Path, dataset_dir: Path, n: int) -> Setting:
    torch.set_num_threads(2)
    data = load_dataset(dataset_dir)
    train = data.select("train")
    models = Models.load(models_dir, data.arrays["q"][train])
    duration = float(np.median(data.arrays["duration"][train]))

    def real(index: np.ndarray) -> MotionSet:
        q = data.arrays["q"][index]
        return motion_set(q, data.arrays["duration"][index], predict(models, q))

    own = data.select("train", mirrored=False)
    with torch.no_grad():
        q_vq = models.candidates(models.vqvae.codebook.lookup(
            torch.tensor(models.unguided_indices(n, np.random.default_rng(0))))).q.numpy()
    return Setting(models, duration, real(data.select("test", mirrored=False)),
                   real(own[data.arrays["activity"][own] == "squat"]),
                   motion_set(q_vq, np.full(n, duration), predict(models, q_vq)),
                   list(data.manifest["config"]["holdout"]))


def run(models_dir: Path, dataset_dir: Path, bundle_dir: Path | None, iterations: int, n: int) -> dict:
    setup = setting(models_dir, dataset_dir, n)
    reference, duration = setup.reference, setup.duration
    report: dict = {"n": n, "iterations": iterations, "reference_reps": len(reference.q),
                    "training_reps": len(setup.training_reps.q), "holdout": setup.holdout, "bands": {}}
    for preset, band in BANDS.items():
        constraints = load_preset(preset)
        started = time.perf_counter()
        result = guide(setup.models, constraints, n, GuideConfig(iterations=iterations))
        gradient_s = time.perf_counter() - started
        rows = {"Reference": reference, "Training reps": setup.training_reps, "VQ-VAE": setup.unguided,
                "BIGE-gradient": motion_set(result["q"], np.full(n, duration), result["activations"])}
        shares = {"Training reps": in_band(setup.training_reps.activations, band),
                  "VQ-VAE": in_band(setup.unguided.activations, band),
                  "BIGE-gradient": in_band(result["activations"], band),
                  "Reference": in_band(reference.activations, band)}
        timing = {"BIGE-gradient": round(gradient_s, 1)}
        if bundle_dir is not None:
            from bige.runtime.bundle import Bundle
            from bige.runtime.objective import Objective
            from bige.runtime.search import search

            bundle = Bundle.open(bundle_dir)
            started = time.perf_counter()
            samples, _ = search(bundle, Objective(constraints, bank=bundle.bank), n)
            timing["BIGE-search"] = round(time.perf_counter() - started, 1)
            q_s = np.stack([s.q for s in samples])
            act_s = np.stack([s.activations for s in samples])
            rows["BIGE-search"] = motion_set(q_s, np.full(n, duration), act_s)
            shares["BIGE-search"] = in_band(act_s, band)
        tables = {variant: {name: evaluate(ms, reference, variant, band) for name, ms in rows.items()}
                  for variant in ("paper", "corrected")}
        checks = {}
        for variant, table in tables.items():
            base = table["VQ-VAE"]
            checks[variant] = {
                name: {"closer_than_vqvae_table3": closer_columns(table[name], base, table["Reference"]),
                       "fidelity_ratio_vs_vqvae": base["fidelity"]["mean"]
                       / max(table[name]["fidelity"]["mean"], 1e-12)}
                for name in rows if name.startswith("BIGE") or name == "Training reps"}
        report["bands"][preset] = {"band": band, "in_band_share": shares, "tables": tables,
                                   "checks": checks, "seconds": timing}
    return report


def markdown(report: dict) -> str:
    lines = ["# Tables 2 and 3 on our data", "",
             f"{report['n']} samples per generated row; Reference = {report['reference_reps']} held-out "
             f"real reps ({', '.join(report['holdout'])}); Training reps = the "
             f"{report['training_reps']} real squat reps of the training subjects; gradient guidance "
             f"{report['iterations']} Adam iterations. Activations of every row are the surrogate's.",
             "", "Training reps is no generator: its fidelity is how close other people's real squats "
             "come to the held-out subject, the floor for samples that look like the training data.",
             ""]
    for preset, band in report["bands"].items():
        lines += [f"## Band {band['band']} ({preset})", "",
                  "Share of samples with both sides' peak vastus medialis in the band: " + ", ".join(
                      f"{k} {v:.0%}" for k, v in band["in_band_share"].items()),
                  "Wall time: " + ", ".join(f"{k} {v} s" for k, v in band["seconds"].items()), ""]
        for variant, table in band["tables"].items():
            lines += [f"### {variant}", "", "| row | " + " | ".join(KEYS) + " |",
                      "|---" * (len(KEYS) + 1) + "|"]
            for name, figures in table.items():
                lines.append(f"| {name} | " + " | ".join(
                    f"{figures[k]['mean']:.3g} ± {figures[k]['std']:.2g}" for k in KEYS) + " |")
            for name, check in band["checks"][variant].items():
                lines.append(f"\n{name}: Table 3 closer to Reference than VQ-VAE in "
                             f"{check['closer_than_vqvae_table3']} of 6 columns; fidelity "
                             f"{check['fidelity_ratio_vs_vqvae']:.1f}x better than VQ-VAE.")
            lines.append("")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", type=Path, default=Path("cache/models"))
    parser.add_argument("--dataset", type=Path, default=Path("cache/dataset"))
    parser.add_argument("--bundle", type=Path, default=None)
    parser.add_argument("--iterations", type=int, default=3000)
    parser.add_argument("--n", type=int, default=20)
    args = parser.parse_args()
    report = run(args.models, args.dataset, args.bundle, args.iterations, args.n)
    save("tables", report, markdown(report))


if __name__ == "__main__":
    main()
