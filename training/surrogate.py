"""The muscle surrogate: kinematics (B, T, 33) -> 80 activations (B, T, 80) in [0, 1].

A small transformer encoder over the frames of each motion (the paper's: 3 layers, 3 heads,
feed-forward 128, dropout 0.1, sigmoid output). batch_first=True: the authors' code passed
batch-first tensors to a sequence-first module, so its attention mixed different samples of the
batch instead of the frames of one motion (REFERENCE §3). The fast path is disabled so the model
exports to ONNX with standard operators.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import Tensor, nn


@dataclass(frozen=True)
class SurrogateConfig:
    channels: int = 33
    muscles: int = 80
    width: int = 48            # divisible by the heads
    heads: int = 3
    layers: int = 3
    feedforward: int = 128
    dropout: float = 0.1
    max_frames: int = 512

    def to_dict(self) -> dict:
        return asdict(self)


def sinusoidal_positions(frames: int, width: int) -> Tensor:
    position = torch.arange(frames, dtype=torch.float32)[:, None]
    rate = torch.exp(torch.arange(0, width, 2, dtype=torch.float32) * (-math.log(10_000.0) / width))
    table = torch.zeros(frames, width)
    table[:, 0::2] = torch.sin(position * rate)
    table[:, 1::2] = torch.cos(position * rate)
    return table


class Surrogate(nn.Module):
    """Works on normalised kinematics (the VQ-VAE's normalisation)."""

    def __init__(self, config: SurrogateConfig) -> None:
        super().__init__()
        self.config = config
        self.embed = nn.Linear(config.channels, config.width)
        self.register_buffer("positions", sinusoidal_positions(config.max_frames, config.width))
        layer = nn.TransformerEncoderLayer(
            config.width, config.heads, config.feedforward, config.dropout, batch_first=True)
        self.encoder = nn.TransformerEncoder(layer, config.layers, enable_nested_tensor=False)
        self.head = nn.Linear(config.width, config.muscles)

    def forward(self, x: Tensor) -> Tensor:
        """(B, T, 33) -> (B, T, 80) activations."""
        h = self.embed(x) + self.positions[: x.shape[1]]
        return torch.sigmoid(self.head(self.encoder(h)))
