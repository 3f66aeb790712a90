"""A small vectorised CMA-ES (Hansen's (mu/mu_w, lambda)-CMA-ES with rank-one and rank-mu
updates) with an ask/tell interface, and a categorical alternative.

Written by hand for speed at our sizes: the `cmaes` package imports scipy.stats (~1.2 s at start,
REFERENCE §5) and its CMA is O(n^3) per sample at large n; here one generation costs one
eigendecomposition every few generations plus a handful of (lambda, n) matrix products.
State stays private behind read-only properties; the caller's arrays are never modified.
"""

from __future__ import annotations

import numpy as np


class CMA:
    """Minimise f over R^n. `ask()` returns (lambda, n) candidates, `tell(x, f)` updates."""

    def __init__(self, mean: np.ndarray, sigma: float, population: int | None = None,
                 seed: int = 0) -> None:
        n = mean.size
        self._n = n
        self._mean = np.array(mean, dtype=np.float64).ravel()
        self._sigma = float(sigma)
        self._rng = np.random.default_rng(seed)
        self._lambda = population or 4 + int(3 * np.log(n))
        mu = self._lambda // 2
        weights = np.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
        self._weights = weights / weights.sum()
        self._mu = mu
        self._mueff = 1.0 / np.sum(self._weights**2)
        self._cc = (4 + self._mueff / n) / (n + 4 + 2 * self._mueff / n)
        self._cs = (self._mueff + 2) / (n + self._mueff + 5)
        self._c1 = 2 / ((n + 1.3) ** 2 + self._mueff)
        self._cmu = min(1 - self._c1, 2 * (self._mueff - 2 + 1 / self._mueff) / ((n + 2) ** 2 + self._mueff))
        self._damps = 1 + 2 * max(0.0, np.sqrt((self._mueff - 1) / (n + 1)) - 1) + self._cs
        self._chi_n = np.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n**2))
        self._pc = np.zeros(n)
        self._ps = np.zeros(n)
        self._C = np.eye(n)
        self._B = np.eye(n)
        self._D = np.ones(n)
        self._generation = 0
        self._eigen_every = max(1, int(1 / (10 * n * (self._c1 + self._cmu))))

    @property
    def mean(self) -> np.ndarray:
        return self._mean.copy()

    @property
    def sigma(self) -> float:
        return self._sigma

    @property
    def population(self) -> int:
        return self._lambda

    @property
    def generation(self) -> int:
        return self._generation

    def ask(self) -> np.ndarray:
        z = self._rng.standard_normal((self._lambda, self._n))
        return self._mean + self._sigma * (z * self._D) @ self._B.T

    def tell(self, x: np.ndarray, f: np.ndarray) -> None:
        order = np.argsort(f)[: self._mu]
        selected = (x[order] - self._mean) / self._sigma              # (mu, n)
        step = self._weights @ selected
        self._mean = self._mean + self._sigma * step
        inv_sqrt = self._B @ np.diag(1 / self._D) @ self._B.T
        cs, cc, mueff = self._cs, self._cc, self._mueff
        self._ps = (1 - cs) * self._ps + np.sqrt(cs * (2 - cs) * mueff) * inv_sqrt @ step
        norm_ps = np.linalg.norm(self._ps)
        expected = np.sqrt(1 - (1 - cs) ** (2 * (self._generation + 1)))
        hsig = norm_ps / expected < (1.4 + 2 / (self._n + 1)) * self._chi_n
        self._pc = (1 - cc) * self._pc + hsig * np.sqrt(cc * (2 - cc) * mueff) * step
        rank_mu = (selected * self._weights[:, None]).T @ selected
        self._C = ((1 - self._c1 - self._cmu) * self._C + self._c1 * (np.outer(self._pc, self._pc)
                   + (1 - hsig) * self._cc * (2 - self._cc) * self._C) + self._cmu * rank_mu)
        self._sigma *= float(np.exp((self._cs / self._damps) * (norm_ps / self._chi_n - 1)))
        self._generation += 1
        if self._generation % self._eigen_every == 0:
            self._C = (self._C + self._C.T) / 2
            values, self._B = np.linalg.eigh(self._C)
            self._D = np.sqrt(np.maximum(values, 1e-20))


class CategoricalSearch:
    """A categorical alternative for discrete tokens: one distribution over K codes per token,
    updated by the ranked samples (the natural-gradient update of ASNG / the categorical part of
    CatCMA), with a floor on every probability so no code is ruled out for good."""

    def __init__(self, prior: np.ndarray, population: int = 32, lr: float = 0.3,
                 seed: int = 0) -> None:
        self._theta = np.array(prior, dtype=np.float64)              # (L, K), rows sum to 1
        self._theta /= self._theta.sum(axis=1, keepdims=True)
        self._lambda = population
        self._lr = lr
        self._rng = np.random.default_rng(seed)
        self._floor = 1.0 / (self._theta.shape[1] * 50)

    @property
    def theta(self) -> np.ndarray:
        return self._theta.copy()

    @property
    def population(self) -> int:
        return self._lambda

    def ask(self) -> np.ndarray:
        """(lambda, L) code indices."""
        cumulative = np.cumsum(self._theta, axis=1)
        u = self._rng.random((self._lambda, self._theta.shape[0], 1))
        return (u > cumulative[None]).sum(axis=2).clip(max=self._theta.shape[1] - 1)

    def tell(self, codes: np.ndarray, f: np.ndarray) -> None:
        ranks = np.argsort(np.argsort(f))
        quarter = max(1, self._lambda // 4)
        utility = np.where(ranks < quarter, 1.0, np.where(ranks >= self._lambda - quarter, -1.0, 0.0))
        utility /= quarter
        onehot = np.zeros((self._lambda,) + self._theta.shape)
        np.put_along_axis(onehot, codes[..., None], 1.0, axis=2)
        step = np.einsum("l,lik->ik", utility, onehot - self._theta[None])
        theta = np.maximum(self._theta + self._lr * step, self._floor)
        self._theta = theta / theta.sum(axis=1, keepdims=True)
