"""VQ-VAE: shapes, codebook behaviour, a tiny training run with resume, and DDP on 2 processes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the train extra (torch) is not installed")

from conftest import data_path  # noqa: E402

from bige.training.dataset import DatasetConfig, build_dataset  # noqa: E402
from bige.training.train_vqvae import (  # noqa: E402
    Normalisation,
    TrainConfig,
    load_vqvae,
    perplexity,
    train,
)
from bige.training.vqvae import VQVAE, Codebook, VQVAEConfig  # noqa: E402

TINY = VQVAEConfig(width=32, code_dim=16, codes=16, depth=1)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ds")
    trials = data_path("trials")
    build_dataset([trials / "opencap-processing_squat", trials / "nimble_subject4"], out,
                  DatasetConfig(n_frames=48, holdout=("nimble_subject4",)))
    return out


def test_shapes_and_round_trip_of_indices() -> None:
    model = VQVAE(TINY).eval()
    x = torch.randn(3, 48, 33)
    recon, index, _ = model(x)
    assert recon.shape == x.shape and index.shape == (3, 12)
    latents = model.encode(x)
    assert latents.shape == (3, 12, 16)
    np.testing.assert_array_equal(model.quantise(latents), index)
    torch.testing.assert_close(model.decode_indices(index), recon)


def test_codebook_ema_moves_codes_to_the_data_and_resets_dead_ones() -> None:
    book = Codebook(8, 2, decay=0.5).train()
    data = torch.tensor([[5.0, 5.0], [-5.0, 5.0]]).repeat(50, 1)[:, :, None].permute(2, 1, 0)
    for _ in range(30):
        book(data.reshape(1, 2, -1))
    used = torch.unique(book.nearest(data.reshape(2, -1).T))
    centres = book.embedding[used]
    assert torch.cdist(centres, torch.tensor([[5.0, 5.0], [-5.0, 5.0]])).min(dim=0).values.max() < 0.1
    assert book.usage.min() > 0, "no code stays dead: unused ones were reset onto the data"


def test_normalisation_round_trip() -> None:
    q = np.random.default_rng(0).normal(size=(5, 12, 33))
    norm = Normalisation.fit(q)
    np.testing.assert_allclose(norm.invert(norm.apply(q)), q, atol=1e-5)


def test_tiny_training_learns_and_resumes(dataset: Path, tmp_path: Path) -> None:
    config = TrainConfig(iterations=60, batch=8, log_every=20, checkpoint_every=30, warmup=5,
                         model=TINY)
    first = train(dataset, tmp_path, TrainConfig(**{**config.__dict__, "iterations": 30}))
    resumed = train(dataset, tmp_path, config, resume=True)
    model, norm, ckpt = load_vqvae(tmp_path / "vqvae.pt")
    assert ckpt["step"] == 60 and resumed["step"] == 60 and first["step"] == 30
    assert resumed["reconstruction"] < first["reconstruction"]
    assert ckpt["model_config"]["codes"] == 16
    ppl, dead = perplexity(np.array([0, 1, 1, 2]), 4)
    assert dead == 0.25 and 2.0 < ppl < 3.0


def test_ddp_two_processes(dataset: Path, tmp_path: Path) -> None:
    """The same entry point under torchrun with 2 processes (gloo on the CPU)."""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    run = subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port",
         "29517", "-m", "bige.training.train_vqvae", "--dataset", str(dataset), "--out",
         str(tmp_path), "--iterations", "20", "--batch", "4", "--width", "32", "--codes", "16",
         "--code-dim", "16", "--log-every", "10", "--checkpoint-every", "20"],
        capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    _, _, ckpt = load_vqvae(tmp_path / "vqvae.pt")
    assert ckpt["step"] == 20
