"""A network module of one's own: a plain MLP over the observation map.

A module of vpp's Q-network is an ``nn.Module`` class with

- a class attribute ``in_key``: the input it reads (``"observation_map"`` or
  ``"pose_history"``);
- a constructor whose first argument is that input's shape (without the batch), then its
  own keyword arguments (from the config);
- ``out_features``: the width of the feature vector it returns;
- ``forward``: ``(*batch, *in_shape) -> (*batch, out_features)`` for any leading dims.
"""

import torch
from torch import nn


class MapMLP(nn.Module):
    """Flattens the observation map and applies two fully connected layers (ReLU)."""

    in_key = "observation_map"

    def __init__(self, in_shape: tuple[int, ...], hidden: int = 256, out: int = 64) -> None:
        super().__init__()
        self.in_shape = tuple(in_shape)
        self.out_features = out
        size = 1
        for n in self.in_shape:
            size *= n
        self.layers = nn.Sequential(nn.Linear(size, hidden), nn.ReLU(), nn.Linear(hidden, out), nn.ReLU())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        batch = x.shape[: x.dim() - len(self.in_shape)]
        return self.layers(x.reshape(*batch, -1))
