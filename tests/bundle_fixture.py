"""A tiny bundle made by the project's own code for the runtime's tests: a small dataset from one
shared trial, stand-in activations that rise with knee flexion (the tests exercise the pipeline,
not the physiology), a VQ-VAE and a surrogate trained for a few steps, exported to ONNX."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from conftest import data_path


def make_tiny_bundle(root: Path) -> Path:
    import torch

    from bige.export.bundle import export_bundle
    from bige.runtime.coordinates import INDEX, MUSCLES
    from bige.training.dataset import DatasetConfig, build_dataset, load_dataset, write_dataset
    from bige.training.surrogate import SurrogateConfig
    from bige.training.train_surrogate import SurrogateTrainConfig, train_surrogate
    from bige.training.train_vqvae import TrainConfig, train
    from bige.training.vqvae import VQVAEConfig

    torch.set_num_threads(1)
    trials = data_path("trials")
    dataset = root / "dataset"
    build_dataset([trials / "opencap-processing_squat", trials / "addbiomechanics_expert1"], dataset,
                  DatasetConfig(n_frames=32, holdout=("opencap-processing_squat",),
                                activities=("squat",)))
    data = load_dataset(dataset)
    arrays = dict(data.arrays)
    knee = arrays["q"][..., [INDEX["knee_angle_r"], INDEX["knee_angle_l"]]]
    act = np.full(arrays["q"].shape[:2] + (80,), 0.02, dtype=np.float32)
    act[..., MUSCLES.index("vasmed_r")] = 0.05 + 0.25 * knee[..., 0] / 1.8
    act[..., MUSCLES.index("vasmed_l")] = 0.05 + 0.25 * knee[..., 1] / 1.8
    arrays["activations"], arrays["has_activations"] = act, np.ones(len(act), dtype=bool)
    write_dataset(dataset, arrays, dict(data.manifest))

    models = root / "models"
    train(dataset, models, TrainConfig(iterations=40, batch=8, warmup=5, log_every=40,
                                       checkpoint_every=40,
                                       model=VQVAEConfig(width=32, code_dim=8, codes=16, depth=1)))
    train_surrogate(dataset, models / "vqvae.pt", models,
                    SurrogateTrainConfig(epochs=3, model=SurrogateConfig(width=12, heads=3, layers=1,
                                                                         feedforward=16)))
    bundle = root / "bundle"
    export_bundle(models, dataset, bundle)
    return bundle
