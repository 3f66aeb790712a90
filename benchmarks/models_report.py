"""Report the trained models on the held-out subject: VQ-VAE reconstruction, codebook usage and
FK joint error; surrogate R^2 / RMSE beside the paper's supplementary Table 1.

    python benchmarks/models_report.py --models cache/models --dataset cache/dataset

Writes benchmarks/results/models.json and models.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from results_io import save

from bige.training.train_vqvae import evaluate_vqvae

PAPER_TABLE1 = {  # R^2, RMSE (supplementary Table 1)
    "soleus_l": (0.639, 0.117), "soleus_r": (0.614, 0.119), "vasint_l": (0.665, 0.068),
    "vasint_r": (0.676, 0.063), "vaslat_l": (0.873, 0.112), "vaslat_r": (0.799, 0.134),
    "vasmed_l": (0.727, 0.089), "vasmed_r": (0.679, 0.092),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", type=Path, default=Path("cache/models"))
    parser.add_argument("--dataset", type=Path, default=Path("cache/dataset"))
    args = parser.parse_args()
    vq = evaluate_vqvae(args.models / "vqvae.pt", args.dataset)
    surrogate = torch.load(args.models / "surrogate.pt", weights_only=False)["report"]
    report = {"vqvae": vq, "surrogate": surrogate}
    lines = ["# Trained models on the held-out subject", "",
             f"VQ-VAE (step {vq['step']}, {vq['held_out_reps']} held-out reps): reconstruction RMSE "
             f"{vq['rmse_mean_rotations_deg']} deg (rotations, mean over coordinates), "
             f"{vq['rmse_mean_translations_cm']} cm (pelvis translation); FK joint-centre error "
             f"{vq['joint_position_error_mm']} mm; codebook perplexity {vq['perplexity']} of "
             f"{vq['codes']} codes, dead codes {vq['dead_code_share']:.0%}.", "",
             "| coordinate | RMSE |", "|---|---|"]
    lines += [f"| {c} | {v} |" for c, v in vq["rmse_per_coordinate"].items()]
    lines += ["", f"Surrogate ({surrogate['reps']} held-out reps): mean R^2 over 80 muscles "
              f"{surrogate['mean_r2_all80']} (median {surrogate['median_r2_all80']}: muscles the "
              "held-out reps barely use have near-zero variance), mean RMSE "
              f"{surrogate['mean_rmse_all80']}.", "",
              "| muscle | R^2 | RMSE | paper R^2 | paper RMSE |", "|---|---|---|---|---|"]
    for muscle, (r2, rmse) in PAPER_TABLE1.items():
        ours = surrogate["table1"][muscle]
        lines.append(f"| {muscle} | {ours['r2']} | {ours['rmse']} | {r2} | {rmse} |")
    save("models", report, "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
