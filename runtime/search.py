"""Gradient-free guided search on the CPU: CMA-ES over codebook tokens, then finite-difference
refinement of the continuous latents in a low-dimensional subspace.

1. Tokens. Each motion is L tokens, each one of K codebook vectors. CMA-ES searches a continuous
   per-token embedding of the codebook (its first `embedding_dims` principal components, scaled to
   unit variance); a candidate is snapped token by token to the nearest code. (`method =
   "categorical"` searches per-token categorical distributions instead.) Every sample starts from
   the codes of a different training rep, so samples differ.
2. Refinement. From the best codes, the continuous latents are polished along the principal
   directions of the training latents: antithetic probes +-sigma u_i give a gradient estimate,
   then three step sizes are tried along it; sigma shrinks when no step helps.

Every generation evaluates the populations of all samples in one onnxruntime call (the bundle's
pipeline graph: decoder, foot-chain FK and surrogate).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .bundle import Bundle
from .cma import CMA, CategoricalSearch
from .errors import BigeError
from .objective import Candidates, Objective


@dataclass(frozen=True)
class SearchConfig:
    method: str = "cma"             # "cma" (embedding, snapped) or "categorical"
    generations: int = 40
    population: int = 24
    embedding_dims: int = 6
    sigma: float = 0.6              # initial CMA step, in embedding standard deviations
    refine_steps: int = 12
    refine_dims: int = 16
    refine_sigma: float = 0.05      # probe size, in latent units
    seed: int = 0

    def __post_init__(self) -> None:
        if self.method not in ("cma", "categorical"):
            raise BigeError(f"search method must be 'cma' or 'categorical', not {self.method!r}")


@dataclass
class Sample:
    """One searched motion: what it is, how good, and how the search got there."""

    codes: np.ndarray               # (L,)
    latents: np.ndarray             # (L, D) after refinement
    objective: float
    terms: dict[str, float]
    met: dict[str, bool]
    q: np.ndarray                   # (T, 33)
    activations: np.ndarray         # (T, 80)
    contacts: np.ndarray            # (T, C, 3)
    trace: list[float] = field(default_factory=list)   # best objective per generation


class Evaluator:
    """latents (M, L, D) -> objective values (M,) and everything behind them, in one call."""

    # Candidates per onnxruntime call at most: a generation of 20 samples x 24 is split into a few
    # calls (each sample's population stays in one), which keeps peak memory near 300 MB instead of
    # the 1 GB one 480-candidate call took, at no cost in throughput (REFERENCE §5: larger
    # batches did not raise it).
    chunk = 96

    def __init__(self, bundle: Bundle, objective: Objective, fk_params: np.ndarray | None = None) -> None:
        self.bundle, self.objective, self.fk_params = bundle, objective, fk_params
        self.calls, self.candidates, self.seconds = 0, 0, 0.0

    def __call__(self, latents: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray], dict]:
        started = time.perf_counter()
        parts = [self.bundle.evaluate(latents[i : i + self.chunk], self.fk_params)
                 for i in range(0, len(latents), self.chunk)]
        out = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        self.seconds += time.perf_counter() - started
        self.calls += 1
        self.candidates += len(latents)
        # the terms in onnxruntime's float32: float64 copies cost 60 % of the objective's time,
        # and the search only compares values (the reported figures are recomputed in float64)
        c = Candidates(out["q"], out["contacts"], out["activations"], latents)
        terms = self.objective.terms(c)
        return np.asarray(self.objective.total(terms)), terms, out


class Embedding:
    """Per-token continuous coordinates of the codebook: principal components, unit variance."""

    def __init__(self, codebook: np.ndarray, dims: int) -> None:
        center = codebook.mean(axis=0)
        _, _, vt = np.linalg.svd(codebook - center, full_matrices=False)
        self.components = vt[:dims]                                   # (p, D)
        coords = (codebook - center) @ self.components.T              # (K, p)
        self.scale = coords.std(axis=0) + 1e-12
        self.points = coords / self.scale                             # (K, p)

    def snap(self, y: np.ndarray) -> np.ndarray:
        """(..., L, p) -> (..., L) nearest code per token."""
        flat = y.reshape(-1, y.shape[-1])
        d = (flat**2).sum(1)[:, None] - 2 * flat @ self.points.T + (self.points**2).sum(1)
        return d.argmin(axis=1).reshape(y.shape[:-1])


def _subspace(bank: np.ndarray, dims: int) -> np.ndarray:
    """(dims, L*D) orthonormal principal directions of the training latents."""
    flat = bank.reshape(len(bank), -1)
    _, _, vt = np.linalg.svd(flat - flat.mean(axis=0), full_matrices=False)
    return vt[:dims]


def search(bundle: Bundle, objective: Objective, n: int, config: SearchConfig = SearchConfig(),
           fk_params: np.ndarray | None = None, starts: np.ndarray | None = None,
           progress: Callable[[int, int], None] | None = None) -> tuple[list[Sample], dict]:
    """n samples minimising the objective. starts: (n, L) codes to start from (default: the
    codes of n training reps, chosen by the seed). Returns the samples and timing figures."""
    started = time.perf_counter()
    rng = np.random.default_rng(config.seed)
    evaluate = Evaluator(bundle, objective, fk_params)
    codebook = bundle.codebook
    tokens = bundle.tokens
    if starts is None:
        starts = bundle.bank_codes[rng.choice(len(bundle.bank_codes), n, replace=n > len(bundle.bank_codes))]
    best_codes = np.array(starts, dtype=np.int64)
    best_value = np.full(n, np.inf)
    traces: list[list[float]] = [[] for _ in range(n)]
    stamps: list[float] = []            # seconds since the start, one per generation / step
    total_steps = config.generations + config.refine_steps

    embedding = Embedding(codebook, config.embedding_dims)
    if config.method == "cma":
        optimisers = []
        for i in range(n):
            mean = ((codebook[best_codes[i]] - codebook.mean(0)) @ embedding.components.T) / embedding.scale
            optimisers.append(CMA(mean.ravel(), config.sigma, config.population, seed=config.seed * 1000 + i))
    else:
        counts = np.stack([np.bincount(bundle.bank_codes[:, t], minlength=len(codebook))
                           for t in range(tokens)]) + 1.0
        prior = counts / counts.sum(axis=1, keepdims=True)
        optimisers = [CategoricalSearch(prior, config.population, seed=config.seed * 1000 + i)
                      for i in range(n)]

    for generation in range(config.generations):
        asked = [opt.ask() for opt in optimisers]
        if config.method == "cma":
            codes = np.stack([embedding.snap(a.reshape(len(a), tokens, -1)) for a in asked])
        else:
            codes = np.stack(asked)                                   # (n, lambda, L)
        values, _, _ = evaluate(codebook[codes.reshape(-1, tokens)])
        values = values.reshape(n, -1)
        for i, opt in enumerate(optimisers):
            opt.tell(asked[i], values[i])
            j = int(values[i].argmin())
            if values[i, j] < best_value[i]:
                best_value[i], best_codes[i] = values[i, j], codes[i, j]
            traces[i].append(float(best_value[i]))
        stamps.append(time.perf_counter() - started)
        if progress:
            progress(generation + 1, total_steps)

    latents, values = _refine(evaluate, codebook[best_codes], best_value, bundle.bank, config,
                              traces, progress, total_steps, stamps, started)
    _, _, out = evaluate(latents)
    final = Candidates(out["q"].astype(np.float64), out["contacts"].astype(np.float64),
                       out["activations"].astype(np.float64), latents)
    terms = objective.terms(final)
    final_values, met = np.asarray(objective.total(terms)), objective.met(final)
    samples = [
        Sample(best_codes[i], latents[i], float(final_values[i]),
               {k: float(v[i]) for k, v in terms.items()}, {k: bool(v[i]) for k, v in met.items()},
               out["q"][i], out["activations"][i], out["contacts"][i], traces[i])
        for i in range(n)
    ]
    wall = time.perf_counter() - started
    timing = {"wall_s": wall, "onnxruntime_s": evaluate.seconds, "calls": evaluate.calls,
              "candidates": evaluate.candidates, "outside_onnxruntime_share": 1 - evaluate.seconds / wall,
              "stamps_s": stamps}
    return samples, timing


def _refine(evaluate: Evaluator, latents: np.ndarray, values: np.ndarray, bank: np.ndarray,
            config: SearchConfig, traces: list[list[float]],
            progress: Callable[[int, int], None] | None, total_steps: int, stamps: list[float],
            started: float) -> tuple[np.ndarray, np.ndarray]:
    """Finite-difference descent in the training latents' principal subspace, all samples and all
    probes batched in one call per half-step."""
    n, shape = len(latents), latents.shape[1:]
    basis = _subspace(bank, config.refine_dims)                       # (k, L*D)
    k = len(basis)
    z = latents.reshape(n, -1).astype(np.float64)
    sigma = np.full(n, config.refine_sigma)
    for step in range(config.refine_steps):
        probes = np.concatenate([z[:, None] + sigma[:, None, None] * basis[None],
                                 z[:, None] - sigma[:, None, None] * basis[None]], axis=1)  # (n, 2k, d)
        f, _, _ = evaluate(probes.reshape(-1, *shape).astype(np.float32))
        f = f.reshape(n, 2 * k)
        gradient = np.einsum("nk,kd->nd", (f[:, :k] - f[:, k:]) / (2 * sigma[:, None]), basis)
        direction = gradient / (np.linalg.norm(gradient, axis=1, keepdims=True) + 1e-12)
        sizes = np.array([1.0, 3.0, 9.0])
        trials = z[:, None] - (sigma[:, None] * sizes)[:, :, None] * direction[:, None]   # (n, 3, d)
        g, _, _ = evaluate(trials.reshape(-1, *shape).astype(np.float32))
        g = g.reshape(n, len(sizes))
        best = g.argmin(axis=1)
        for i in range(n):
            if g[i, best[i]] < values[i]:
                values[i], z[i] = g[i, best[i]], trials[i, best[i]]
                if best[i] == len(sizes) - 1:
                    sigma[i] *= 1.5
            else:
                sigma[i] *= 0.5
            traces[i].append(float(values[i]))
        stamps.append(time.perf_counter() - started)
        if progress:
            progress(config.generations + step + 1, total_steps)
    return z.reshape(n, *shape).astype(np.float32), values
