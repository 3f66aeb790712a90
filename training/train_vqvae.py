"""Train the VQ-VAE on a built dataset. Runs as is on one process, or under torchrun with several
(DDP over gloo on the CPU): `torchrun --nproc_per_node 2 -m bige.training.train_vqvae ...`.

Checkpoints (`<out>/vqvae.pt`) carry the model config, the training config, the normalisation,
the optimiser state and the step, so `--resume` continues exactly where a run stopped.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from bige.runtime.coordinates import COORDINATES, IS_ROTATION
from bige.training.dataset import load_dataset
from bige.training.vqvae import VQVAE, VQVAEConfig

log = logging.getLogger("bige")


@dataclass(frozen=True)
class TrainConfig:
    iterations: int = 6_000            # ~3 000 epochs of our ~64 training reps
    batch: int = 32
    lr: float = 2e-4
    warmup: int = 500
    velocity_weight: float = 0.5        # smoothness: reconstruct frame-to-frame differences too
    noise: float = 0.02                  # augmentation: Gaussian noise in normalised units
    offset: float = 0.3                  # augmentation: a constant offset per rep and coordinate
    # (normalised units). With two training subjects the held-out subject's error was mostly a
    # per-rep bias (11 of 15 degrees RMS): its postures sat off the training reps' manifold.
    seed: int = 0
    log_every: int = 200
    checkpoint_every: int = 2_000
    model: VQVAEConfig = field(default_factory=VQVAEConfig)


@dataclass(frozen=True)
class Normalisation:
    """Per-coordinate mean and standard deviation of the training reps (radians, metres)."""

    mean: np.ndarray
    std: np.ndarray

    @staticmethod
    def fit(q: np.ndarray) -> Normalisation:
        flat = q.reshape(-1, q.shape[-1])
        # a floor keeps nearly constant coordinates (a locked mtp, the arms) from blowing up
        std = np.maximum(flat.std(axis=0), np.where(IS_ROTATION, np.radians(1.0), 0.005))
        return Normalisation(flat.mean(axis=0).astype(np.float32), std.astype(np.float32))

    def apply(self, q: np.ndarray) -> np.ndarray:
        return ((q - self.mean) / self.std).astype(np.float32)

    def invert(self, x: np.ndarray) -> np.ndarray:
        return x * self.std + self.mean


def learning_rate(step: int, config: TrainConfig) -> float:
    """Linear warm-up, then cosine decay to a tenth."""
    if step < config.warmup:
        return config.lr * (step + 1) / config.warmup
    progress = (step - config.warmup) / max(1, config.iterations - config.warmup)
    return config.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(1.0, progress))))


def loss_terms(model: torch.nn.Module, x: torch.Tensor, config: TrainConfig) -> dict[str, torch.Tensor]:
    recon, index, commitment = model(x)
    reconstruction = F.smooth_l1_loss(recon, x)
    velocity = F.smooth_l1_loss(recon[:, 1:] - recon[:, :-1], x[:, 1:] - x[:, :-1])
    total = reconstruction + config.velocity_weight * velocity + config.model.commitment * commitment
    return {"loss": total, "reconstruction": reconstruction, "velocity": velocity,
            "commitment": commitment, "index": index}


def perplexity(index: np.ndarray, codes: int) -> tuple[float, float]:
    """Perplexity of the code usage and the share of codes never used."""
    counts = np.bincount(index.ravel(), minlength=codes).astype(np.float64)
    p = counts / counts.sum()
    entropy = -np.sum(p[p > 0] * np.log(p[p > 0]))
    return float(np.exp(entropy)), float(np.mean(counts == 0))


def _distributed() -> tuple[int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not torch.distributed.is_initialized():
        torch.distributed.init_process_group("gloo")
    rank = torch.distributed.get_rank() if world > 1 else 0
    return rank, world


def save_checkpoint(path: Path, model: VQVAE, optimiser: torch.optim.Optimizer, step: int,
                    config: TrainConfig, norm: Normalisation, metrics: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save({
        "model": model.state_dict(), "model_config": config.model.to_dict(),
        "train_config": asdict(config) | {"model": config.model.to_dict()},
        "optimiser": optimiser.state_dict(), "step": step,
        "normalisation": {"mean": norm.mean, "std": norm.std},
        "coordinates": list(COORDINATES), "metrics": metrics,
    }, tmp)
    tmp.replace(path)


def load_vqvae(path: Path) -> tuple[VQVAE, Normalisation, dict]:
    """A trained model (eval mode), its normalisation and the whole checkpoint."""
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    model = VQVAE(VQVAEConfig(**ckpt["model_config"]))
    model.load_state_dict(ckpt["model"])
    model.eval()
    norm = Normalisation(ckpt["normalisation"]["mean"], ckpt["normalisation"]["std"])
    return model, norm, ckpt


def train(dataset_dir: Path, out: Path, config: TrainConfig, resume: bool = False) -> dict:
    rank, world = _distributed()
    torch.manual_seed(config.seed + rank)
    rng = np.random.default_rng(config.seed + rank)
    data = load_dataset(dataset_dir)
    train_index = data.select("train")
    q_train = data.arrays["q"][train_index]
    norm = Normalisation.fit(q_train)
    x_train = torch.tensor(norm.apply(q_train))                   # (N, T, 33)

    model = VQVAE(config.model)
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=1e-4)
    out.mkdir(parents=True, exist_ok=True)
    checkpoint = out / "vqvae.pt"
    step = 0
    if resume and checkpoint.exists():
        ckpt = torch.load(checkpoint, map_location="cpu", weights_only=False)
        model.load_state_dict(ckpt["model"])
        optimiser.load_state_dict(ckpt["optimiser"])
        step = int(ckpt["step"])
        rng = np.random.default_rng(config.seed + rank + step)
        if rank == 0:
            log.info("resumed from %s at step %d", checkpoint, step)
    net: torch.nn.Module = model
    if world > 1:
        net = torch.nn.parallel.DistributedDataParallel(model)

    started, metrics = time.perf_counter(), {}
    while step < config.iterations:
        model.train()
        for group in optimiser.param_groups:
            group["lr"] = learning_rate(step, config)
        batch = x_train[rng.integers(0, len(x_train), config.batch)]
        batch = batch + config.noise * torch.randn_like(batch)
        batch = batch + config.offset * torch.randn(batch.shape[0], 1, batch.shape[2])
        terms = loss_terms(net, batch, config)
        optimiser.zero_grad(set_to_none=True)
        terms["loss"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        optimiser.step()
        step += 1
        if rank == 0 and (step % config.log_every == 0 or step == config.iterations):
            ppl, dead = perplexity(terms["index"].numpy(), config.model.codes)
            metrics = {"step": step, "loss": terms["loss"].item(),
                       "reconstruction": terms["reconstruction"].item(),
                       "velocity": terms["velocity"].item(), "perplexity_batch": ppl,
                       "seconds": round(time.perf_counter() - started, 1)}
            log.info("step %d loss %.4f recon %.4f vel %.4f ppl %.1f (%.0f s)", step,
                     metrics["loss"], metrics["reconstruction"], metrics["velocity"], ppl,
                     metrics["seconds"])
        if rank == 0 and (step % config.checkpoint_every == 0 or step == config.iterations):
            save_checkpoint(checkpoint, model, optimiser, step, config, norm, metrics)
    if world > 1:
        torch.distributed.barrier()
        torch.distributed.destroy_process_group()
    return metrics


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--iterations", type=int, default=TrainConfig.iterations)
    parser.add_argument("--batch", type=int, default=TrainConfig.batch)
    parser.add_argument("--width", type=int, default=VQVAEConfig.width)
    parser.add_argument("--codes", type=int, default=VQVAEConfig.codes)
    parser.add_argument("--code-dim", type=int, default=VQVAEConfig.code_dim)
    parser.add_argument("--log-every", type=int, default=TrainConfig.log_every)
    parser.add_argument("--checkpoint-every", type=int, default=TrainConfig.checkpoint_every)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--offset", type=float, default=TrainConfig.offset)
    parser.add_argument("--resume", action="store_true")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    config = TrainConfig(
        iterations=args.iterations, batch=args.batch, seed=args.seed, log_every=args.log_every,
        offset=args.offset,
        checkpoint_every=args.checkpoint_every,
        model=VQVAEConfig(width=args.width, codes=args.codes, code_dim=args.code_dim))
    train(args.dataset, args.out, config, resume=args.resume)


if __name__ == "__main__":
    main()


def evaluate_vqvae(checkpoint: Path, dataset_dir: Path) -> dict:
    """On the held-out subject(s): reconstruction RMSE per coordinate (degrees; cm for the pelvis
    translation), FK joint-centre error (mm, generic skeleton), and the codebook's usage over the
    training reps (perplexity, share of dead codes)."""
    from bige.runtime.kinematics import forward_kinematics
    from bige.runtime.skeleton import default_skeleton

    model, norm, ckpt = load_vqvae(checkpoint)
    data = load_dataset(dataset_dir)
    test = data.select("test", mirrored=False)
    train_index = data.select("train")
    with torch.no_grad():
        def reconstruct(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            recon, index, _ = model(torch.tensor(norm.apply(q)))
            return norm.invert(recon.numpy()), index.numpy()

        q_test = data.arrays["q"][test]
        r_test, _ = reconstruct(q_test)
        _, train_codes = reconstruct(data.arrays["q"][train_index])
    error = r_test - q_test
    scale = np.where(IS_ROTATION, np.degrees(1.0), 100.0)
    rmse = np.sqrt((error**2).mean(axis=(0, 1))) * scale
    skeleton = default_skeleton()
    joints_a = forward_kinematics(skeleton, q_test).joint_centers
    joints_b = forward_kinematics(skeleton, r_test).joint_centers
    mpjpe = np.linalg.norm(joints_a - joints_b, axis=-1).mean() * 1000
    ppl, dead = perplexity(train_codes, model.config.codes)
    return {
        "held_out_reps": int(len(test)), "step": int(ckpt["step"]),
        "rmse_per_coordinate": {c: round(float(v), 3) for c, v in zip(COORDINATES, rmse, strict=True)},
        "rmse_units": "degrees; cm for pelvis_tx/ty/tz",
        "rmse_mean_rotations_deg": round(float(rmse[IS_ROTATION].mean()), 3),
        "rmse_mean_translations_cm": round(float(rmse[~IS_ROTATION].mean()), 3),
        "joint_position_error_mm": round(float(mpjpe), 2),
        "perplexity": round(ppl, 2), "dead_code_share": round(dead, 3), "codes": model.config.codes,
    }
