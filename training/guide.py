"""Gradient guidance (the paper's method, LIMO-style): Adam on the continuous latents through
decoder -> forward kinematics -> surrogate, the decoder and surrogate frozen.

This is the reference the gradient-free CPU runtime must beat. Defaults avoid the authors'
quirks (REFERENCE §3): every term stays active to the end and no sample is dropped afterwards.
The supplementary's schedule (proximity only for the first 500 iterations, the other terms ramped
in, proximity only again at the end) is an option.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from bige.runtime.constraints import Constraints
from bige.runtime.objective import Candidates, Objective
from bige.runtime.skeleton import Skeleton, default_skeleton
from bige.training.fk import ForwardKinematics
from bige.training.surrogate import Surrogate
from bige.training.train_surrogate import load_surrogate
from bige.training.train_vqvae import Normalisation, load_vqvae
from bige.training.vqvae import VQVAE


@dataclass(frozen=True)
class GuideConfig:
    iterations: int = 3000
    lr: float = 0.01
    schedule: bool = False          # the supplementary's warm-up / ramp / cool-down
    warmup: int = 500
    ramp: int = 500
    cooldown: int = 500
    seed: int = 0


@dataclass
class Models:
    """The trained pieces, frozen, with what they need."""

    vqvae: VQVAE
    surrogate: Surrogate
    fk: ForwardKinematics
    norm: Normalisation
    bank: torch.Tensor              # (N, L, D) training latents (continuous encoder outputs)
    code_prior: np.ndarray          # (L, K) per-position code frequencies of the training reps
    frames: int

    @staticmethod
    def load(folder: Path, dataset_q: np.ndarray, skeleton: Skeleton | None = None) -> Models:
        vqvae, norm, _ = load_vqvae(folder / "vqvae.pt")
        surrogate, _ = load_surrogate(folder / "surrogate.pt")
        # the objective needs only the foot points: FK of the pelvis-to-toes chain
        fk = ForwardKinematics.from_skeleton((skeleton or default_skeleton()).foot_chain())
        for module in (vqvae, surrogate, fk):
            module.eval()
            for p in module.parameters():
                p.requires_grad_(False)
        with torch.no_grad():
            bank = vqvae.encode(torch.tensor(norm.apply(dataset_q)))
            index = vqvae.quantise(bank).numpy()                    # (N, L)
        codes = vqvae.config.codes
        prior = np.stack([np.bincount(index[:, i], minlength=codes) for i in range(index.shape[1])])
        prior = (prior + 1e-3) / (prior + 1e-3).sum(axis=1, keepdims=True)
        return Models(vqvae, surrogate, fk, norm, bank, prior, dataset_q.shape[1])

    def unguided_indices(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """VQ-VAE samples without guidance: each token drawn from the training reps' code
        frequencies at its position (there is no autoregressive prior in BIGE)."""
        return np.stack([[rng.choice(len(p), p=p) for p in self.code_prior] for _ in range(n)])

    def candidates(self, latents: torch.Tensor) -> Candidates:
        """Decode continuous latents (B, L, D) into what the objective looks at."""
        x = self.vqvae.decode_latents(latents)                      # (B, T, 33) normalised
        mean = torch.as_tensor(self.norm.mean, dtype=x.dtype)
        std = torch.as_tensor(self.norm.std, dtype=x.dtype)
        q = x * std + mean
        _, _, _, contacts, _ = self.fk(q)
        return Candidates(q, contacts, self.surrogate(x), latents)


def term_weights(step: int, config: GuideConfig) -> float:
    """Share of the non-proximity terms at a step (1 without the schedule)."""
    if not config.schedule:
        return 1.0
    end = config.iterations - config.cooldown
    if step < config.warmup or step >= end:
        return 0.0
    return min(1.0, (step - config.warmup + 1) / config.ramp)


def guide(models: Models, constraints: Constraints, n: int, config: GuideConfig) -> dict:
    """n guided samples. Returns latents, q (n, T, 33), per-sample objective and the trace."""
    rng = np.random.default_rng(config.seed)
    torch.manual_seed(config.seed)
    start = models.vqvae.codebook.lookup(torch.tensor(models.unguided_indices(n, rng)))
    latents = start.clone().requires_grad_(True)
    objective = Objective(constraints, bank=models.bank)
    optimiser = torch.optim.Adam([latents], lr=config.lr)
    trace, started = [], time.perf_counter()
    for step in range(config.iterations):
        values = objective.terms(models.candidates(latents))
        share = term_weights(step, config)
        weights = constraints.weights
        loss = sum((weights[k] * (v if k == "proximity" else share * v)).sum() for k, v in values.items())
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()
        trace.append(loss.item() / n)
    with torch.no_grad():
        final = models.candidates(latents)
        values = objective.terms(final)
        total = objective.total(values)
    return {
        "latents": latents.detach().numpy(), "q": final.q.numpy(),
        "activations": final.activations.numpy(), "contacts": final.contacts.numpy(),
        "objective": total.numpy(), "terms": {k: v.numpy() for k, v in values.items()},
        "trace": trace, "seconds": time.perf_counter() - started,
    }
