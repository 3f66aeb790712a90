"""A T2M-GPT-style VQ-VAE over joint kinematics: Conv1d encoder and decoder with two x2
down/upsamplings and dilated residual blocks, and an EMA codebook with dead-code reset.

A motion of T frames (T divisible by 4) becomes T/4 tokens, each one of `codes` vectors.

Sizes for our data and our runtime (the defaults): about 70 training reps x 25 tokens = 1 750
token instances, so a codebook of 512 (the paper's) would be mostly dead; 128 codes of dimension
64 keep ~14 instances per code. Width 128 makes the decoder ~0.07 GFLOP per 100-frame motion
(REFERENCE §5: 0.24 at 256, 0.92 at 512), so the CPU runtime decodes ~1 000 candidates per second.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn


@dataclass(frozen=True)
class VQVAEConfig:
    channels: int = 33          # coordinates per frame
    width: int = 128            # conv channels
    code_dim: int = 64
    codes: int = 128
    depth: int = 2              # residual blocks per resolution
    dilation_growth: int = 3
    decay: float = 0.99         # EMA decay of the codebook
    commitment: float = 0.02

    def to_dict(self) -> dict:
        return asdict(self)


class ResBlock(nn.Module):
    def __init__(self, width: int, dilation: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv1d(width, width, 3, padding=dilation, dilation=dilation)
        self.conv2 = nn.Conv1d(width, width, 1)

    def forward(self, x: Tensor) -> Tensor:
        return x + self.conv2(F.relu(self.conv1(F.relu(x))))


def _resnet(width: int, depth: int, growth: int, reverse: bool = False) -> nn.Sequential:
    dilations = [growth**i for i in range(depth)]
    if reverse:
        dilations = dilations[::-1]
    return nn.Sequential(*(ResBlock(width, d) for d in dilations))


class Encoder(nn.Module):
    def __init__(self, c: VQVAEConfig) -> None:
        super().__init__()
        layers: list[nn.Module] = [nn.Conv1d(c.channels, c.width, 3, padding=1), nn.ReLU()]
        for _ in range(2):  # two x2 downsamplings: T -> T/4
            layers += [nn.Conv1d(c.width, c.width, 4, stride=2, padding=1),
                       _resnet(c.width, c.depth, c.dilation_growth)]
        layers.append(nn.Conv1d(c.width, c.code_dim, 3, padding=1))
        self.net = nn.Sequential(*layers)

    def forward(self, x: Tensor) -> Tensor:          # (B, C, T) -> (B, D, T/4)
        return self.net(x)


class Decoder(nn.Module):
    def __init__(self, c: VQVAEConfig) -> None:
        super().__init__()
        layers: list[nn.Module] = [nn.Conv1d(c.code_dim, c.width, 3, padding=1), nn.ReLU()]
        for _ in range(2):  # two x2 upsamplings: T/4 -> T
            layers += [_resnet(c.width, c.depth, c.dilation_growth, reverse=True),
                       nn.Upsample(scale_factor=2, mode="nearest"),
                       nn.Conv1d(c.width, c.width, 3, padding=1)]
        layers += [nn.Conv1d(c.width, c.width, 3, padding=1), nn.ReLU(),
                   nn.Conv1d(c.width, c.channels, 3, padding=1)]
        self.net = nn.Sequential(*layers)

    def forward(self, z: Tensor) -> Tensor:          # (B, D, T/4) -> (B, C, T)
        return self.net(z)


class Codebook(nn.Module):
    """EMA vector quantiser (van den Oord et al. 2017, Razavi et al. 2019). Its statistics are
    buffers, so checkpoints, resuming and export keep them."""

    def __init__(self, codes: int, dim: int, decay: float) -> None:
        super().__init__()
        self.decay = decay
        self.register_buffer("embedding", torch.randn(codes, dim) * 0.1)
        self.register_buffer("ema_count", torch.ones(codes))
        self.register_buffer("ema_sum", self.embedding.clone())
        self.register_buffer("usage", torch.zeros(codes))       # recent use, for dead codes
        self.register_buffer("initialised", torch.tensor(False))

    def nearest(self, flat: Tensor) -> Tensor:
        """Index of the nearest code for each row of flat (N, D)."""
        distance = (flat.pow(2).sum(1, keepdim=True) - 2 * flat @ self.embedding.T
                    + self.embedding.pow(2).sum(1)[None, :])
        return distance.argmin(dim=1)

    def lookup(self, index: Tensor) -> Tensor:        # (...,) -> (..., D)
        return F.embedding(index, self.embedding)

    def forward(self, z: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """z (B, D, L) -> quantised (B, D, L) with straight-through gradients, indices (B, L),
        commitment loss."""
        flat = z.permute(0, 2, 1).reshape(-1, z.shape[1])           # (B*L, D)
        if self.training and not bool(self.initialised):
            self._reset(flat, torch.ones(self.embedding.shape[0], dtype=torch.bool))
            self.initialised.fill_(True)
        index = self.nearest(flat)
        quantised = self.lookup(index)
        if self.training:
            self._update(flat, index)
        commitment = F.mse_loss(flat, quantised.detach())
        quantised = flat + (quantised - flat).detach()               # straight-through
        out = quantised.reshape(z.shape[0], z.shape[2], -1).permute(0, 2, 1)
        return out, index.reshape(z.shape[0], z.shape[2]), commitment

    @torch.no_grad()
    def _update(self, flat: Tensor, index: Tensor) -> None:
        onehot = F.one_hot(index, self.embedding.shape[0]).to(flat.dtype)  # (N, K)
        count, total = onehot.sum(0), onehot.T @ flat
        if torch.distributed.is_available() and torch.distributed.is_initialized():
            torch.distributed.all_reduce(count)
            torch.distributed.all_reduce(total)
        self.ema_count.mul_(self.decay).add_(count, alpha=1 - self.decay)
        self.ema_sum.mul_(self.decay).add_(total, alpha=1 - self.decay)
        n = self.ema_count.sum()
        smoothed = (self.ema_count + 1e-5) / (n + 1e-5 * len(self.ema_count)) * n  # Laplace
        self.embedding.copy_(self.ema_sum / smoothed[:, None])
        self.usage.mul_(0.99).add_(count)
        dead = self.usage < 1e-3
        if dead.any():
            self._reset(flat, dead)

    @torch.no_grad()
    def _reset(self, flat: Tensor, which: Tensor) -> None:
        """Dead-code reset: move unused codes onto random encoder outputs of this batch."""
        k = int(which.sum())
        pick = torch.randint(0, flat.shape[0], (k,), device=flat.device)
        fresh = flat[pick] + 1e-3 * torch.randn_like(flat[pick])
        if torch.distributed.is_available() and torch.distributed.is_initialized():
            torch.distributed.broadcast(fresh, 0)                    # same codes on every rank
        self.embedding[which] = fresh
        self.ema_sum[which] = fresh
        self.ema_count[which] = 1.0
        self.usage[which] = 1.0


class VQVAE(nn.Module):
    """Works in normalised units: x = (q - mean) / std per coordinate, shape (B, T, 33)."""

    def __init__(self, config: VQVAEConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = Encoder(config)
        self.codebook = Codebook(config.codes, config.code_dim, config.decay)
        self.decoder = Decoder(config)

    def encode(self, x: Tensor) -> Tensor:
        """(B, T, C) -> continuous latents (B, T/4, D)."""
        return self.encoder(x.transpose(1, 2)).transpose(1, 2)

    def quantise(self, latents: Tensor) -> Tensor:
        """(B, L, D) -> code indices (B, L)."""
        flat = latents.reshape(-1, latents.shape[-1])
        return self.codebook.nearest(flat).reshape(latents.shape[:-1])

    def decode_latents(self, latents: Tensor) -> Tensor:
        """(B, L, D) continuous latents -> (B, 4L, C)."""
        return self.decoder(latents.transpose(1, 2)).transpose(1, 2)

    def decode_indices(self, index: Tensor) -> Tensor:
        """(B, L) code indices -> (B, 4L, C)."""
        return self.decode_latents(self.codebook.lookup(index))

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Reconstruction (B, T, C), indices (B, T/4), commitment loss."""
        z = self.encoder(x.transpose(1, 2))
        quantised, index, commitment = self.codebook(z)
        return self.decoder(quantised).transpose(1, 2), index, commitment
