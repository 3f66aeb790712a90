"""Train the muscle surrogate on a dataset's activations (static optimisation or OpenCap's).

Inputs are normalised with the VQ-VAE's normalisation (the surrogate sees what the decoder
produces). L1 loss, Adam 2e-4 with weight decay 1e-5, gradient clipping at 1, learning rate halved
when the training loss has not improved for 10 epochs (the paper's settings, on the training loss:
the held-out subject is only looked at for the report).
"""

from __future__ import annotations

import argparse
import logging
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from bige.runtime.coordinates import MUSCLES
from bige.runtime.errors import BigeError
from bige.training.dataset import load_dataset
from bige.training.surrogate import Surrogate, SurrogateConfig
from bige.training.train_vqvae import Normalisation, load_vqvae

log = logging.getLogger("bige")

# The 8 muscles of the paper's supplementary Table 1.
TABLE1_MUSCLES = ("soleus_l", "soleus_r", "vasint_l", "vasint_r", "vaslat_l", "vaslat_r",
                  "vasmed_l", "vasmed_r")


@dataclass(frozen=True)
class SurrogateTrainConfig:
    epochs: int = 400
    batch: int = 16
    lr: float = 2e-4
    weight_decay: float = 1e-5
    seed: int = 0
    model: SurrogateConfig = field(default_factory=SurrogateConfig)


def r2_rmse(predicted: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per muscle over all frames of all reps: R^2 and RMSE. (N, T, M) -> (M,), (M,)."""
    p, t = predicted.reshape(-1, predicted.shape[-1]), target.reshape(-1, target.shape[-1])
    residual = ((p - t) ** 2).sum(0)
    total = ((t - t.mean(0)) ** 2).sum(0)
    return 1.0 - residual / np.maximum(total, 1e-12), np.sqrt(residual / len(p))


def train_surrogate(dataset_dir: Path, vqvae_checkpoint: Path, out: Path,
                    config: SurrogateTrainConfig = SurrogateTrainConfig()) -> dict:
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    data = load_dataset(dataset_dir)
    _, norm, _ = load_vqvae(vqvae_checkpoint)
    has = data.arrays["has_activations"]
    train_index = np.intersect1d(data.select("train"), np.flatnonzero(has))
    test_index = np.intersect1d(data.select("test", mirrored=False), np.flatnonzero(has))
    if len(train_index) == 0:
        raise BigeError(f"{dataset_dir}: no training reps with activations; run "
                        "'bige train activations' first")
    x = torch.tensor(norm.apply(data.arrays["q"]))
    y = torch.tensor(np.nan_to_num(data.arrays["activations"]), dtype=torch.float32)

    model = Surrogate(config.model)
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(optimiser, factor=0.5, patience=10)
    started = time.perf_counter()
    for epoch in range(config.epochs):
        model.train()
        order = rng.permutation(train_index)
        losses = []
        for start in range(0, len(order), config.batch):
            pick = order[start : start + config.batch]
            loss = F.l1_loss(model(x[pick]), y[pick])
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            optimiser.step()
            losses.append(loss.item())
        scheduler.step(float(np.mean(losses)))
        if epoch % 50 == 0 or epoch == config.epochs - 1:
            log.info("epoch %d train L1 %.4f (%.0f s)", epoch, np.mean(losses),
                     time.perf_counter() - started)

    report = evaluate_surrogate(model, norm, data.arrays, test_index)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / ".surrogate.pt.tmp"
    torch.save({"model": model.state_dict(), "model_config": config.model.to_dict(),
                "train_config": asdict(config) | {"model": config.model.to_dict()},
                "muscles": list(MUSCLES), "report": report,
                "activation_source": data.manifest.get("activation_source")}, tmp)
    tmp.replace(out / "surrogate.pt")
    return report


def evaluate_surrogate(model: Surrogate, norm: Normalisation, arrays: dict, index: np.ndarray) -> dict:
    """R^2 and RMSE on the given reps: the Table 1 muscles and the mean over all 80."""
    if len(index) == 0:
        return {}
    model.eval()
    with torch.no_grad():
        predicted = model(torch.tensor(norm.apply(arrays["q"][index]))).numpy()
    r2, rmse = r2_rmse(predicted, arrays["activations"][index])
    return {
        "reps": int(len(index)),
        "table1": {m: {"r2": round(float(r2[MUSCLES.index(m)]), 3),
                       "rmse": round(float(rmse[MUSCLES.index(m)]), 3)} for m in TABLE1_MUSCLES},
        "mean_r2_all80": round(float(np.mean(r2)), 3),
        # muscles the held-out reps barely use (target variance ~0) make R^2 meaningless there
        "median_r2_all80": round(float(np.median(r2)), 3),
        "mean_rmse_all80": round(float(np.mean(rmse)), 3),
    }


def load_surrogate(path: Path) -> tuple[Surrogate, dict]:
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    model = Surrogate(SurrogateConfig(**ckpt["model_config"]))
    model.load_state_dict(ckpt["model"])
    model.eval()
    return model, ckpt


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, required=True)
    parser.add_argument("--vqvae", type=Path, required=True, help="vqvae.pt (for normalisation)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--epochs", type=int, default=SurrogateTrainConfig.epochs)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    report = train_surrogate(args.dataset, args.vqvae, args.out, SurrogateTrainConfig(epochs=args.epochs))
    print(report)


if __name__ == "__main__":
    main()
