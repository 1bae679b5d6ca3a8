"""The Q-network's input modules: the O-module (observation map) and the T-module (pose history).

Each module reads one tensordict key (its class attribute ``in_key``), is built from the
shape of that input without batch dimensions, and maps ``(*batch, *in_shape)`` to
``(*batch, out_features)``, any number of leading batch dimensions included.

>>> import torch
>>> o = OModule((20, 18, 36))
>>> o.in_key, o.conv_out_shape, o.out_features
('observation_map', (48, 4, 9), 64)
>>> o(torch.zeros(3, 20, 18, 36)).shape
torch.Size([3, 64])
>>> o.features(torch.zeros(3, 20, 18, 36)).shape  # conv output before flattening: 48 * 4 * 9 = 1728
torch.Size([3, 48, 4, 9])
>>> t = TModule((5, 6))
>>> t.in_key, t.out_features
('pose_history', 64)
>>> t(torch.zeros(2, 4, 5, 6)).shape  # (B, T, N, 6): leading dims are kept
torch.Size([2, 4, 64])
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import nn

from vpp.transforms.observation_map import shares_from_counts

__all__ = ["OModule", "TModule", "mlp"]


def mlp(in_features: int, sizes: Sequence[int]) -> nn.Sequential:
    """Fully connected layers ``in_features -> sizes[0] -> ... -> sizes[-1]``, ReLU after each."""
    layers: list[nn.Module] = []
    for size in sizes:
        layers += [nn.Linear(in_features, int(size)), nn.ReLU()]
        in_features = int(size)
    return nn.Sequential(*layers)


def compute_dtype(device_type: str) -> torch.dtype:
    """The dtype a forward pass computes in on ``device_type``: autocast's, or float32."""
    return torch.get_autocast_dtype(device_type) if torch.is_autocast_enabled(device_type) else torch.float32


def _ints(values: Sequence[int] | int, what: str) -> tuple[int, ...]:
    try:
        out = (int(values),) if isinstance(values, int) else tuple(int(v) for v in values)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{what} must be a sequence of ints, got {values!r}") from error
    if any(v < 1 for v in out):
        raise ValueError(f"{what} must be positive, got {out}")
    return out


class OModule(nn.Module):
    """Convolutions then fully connected layers over the observation map ``(C, H, W)``.

    The map may come as float shares or as integer counts (``ObservationMap(dtype="uint8")``,
    what a compact replay buffer stores): counts are turned into the same shares first
    (:func:`~vpp.transforms.observation_map.shares_from_counts`). Under ``torch.autocast``
    the input is cast to (or the shares made in) the autocast dtype before it is padded,
    so the padding copies half the bytes.

    The channels are ``segment * num_classes + class``, ``H`` the polar rows and ``W`` the
    azimuth columns. The azimuth wraps around, so each convolution pads ``W`` circularly
    (with ``circular_azimuth``; zeros otherwise) and ``H`` with zeros. With circular padding
    and ``W`` divisible by ``stride ** len(conv_channels)``, rolling the input by that many
    columns rolls the conv output (:meth:`features`) by exactly one column.

    Args:
        in_shape: ``(C, H, W)`` of one observation map.
        conv_channels: output channels of each convolution.
        kernel_size: of every convolution.
        stride: of every convolution.
        padding: of every convolution (on each side).
        fc: sizes of the fully connected layers after flattening; the last is ``out_features``.
        circular_azimuth: pad the azimuth axis circularly instead of with zeros.
    """

    in_key: ClassVar[str] = "observation_map"

    def __init__(
        self,
        in_shape: Sequence[int],
        conv_channels: Sequence[int] = (36, 48),
        kernel_size: int = 4,
        stride: int = 2,
        padding: int = 1,
        fc: Sequence[int] = (512, 256, 64),
        circular_azimuth: bool = True,
    ) -> None:
        super().__init__()
        self.in_shape = _ints(in_shape, "OModule in_shape")
        if len(self.in_shape) != 3:
            raise ValueError(f"OModule in_shape must be (C, H, W), got {self.in_shape}")
        conv_channels, fc = _ints(conv_channels, "OModule conv_channels"), _ints(fc, "OModule fc")
        if not fc:
            raise ValueError("OModule fc must have at least one layer")
        if padding < 0:
            raise ValueError(f"OModule padding must be >= 0, got {padding}")
        self.padding = int(padding)
        self.circular_azimuth = bool(circular_azimuth)
        # The convolutions pad the polar axis with zeros themselves (no copy); only the
        # azimuth's circular padding is done by hand, as one concatenation per layer.
        conv_padding = (self.padding, 0) if self.circular_azimuth else (self.padding, self.padding)
        convs, channels = [], self.in_shape[0]
        for out in conv_channels:
            convs.append(
                nn.Conv2d(channels, out, kernel_size=int(kernel_size), stride=int(stride), padding=conv_padding)
            )
            channels = out
        self.convs = nn.ModuleList(convs)
        with torch.no_grad():
            try:
                dry = self.features(torch.zeros(1, *self.in_shape))
            except RuntimeError as error:
                raise ValueError(f"OModule: convolutions do not fit the input {self.in_shape}: {error}") from error
        self.conv_out_shape: tuple[int, int, int] = tuple(dry.shape[1:])
        self.fc = mlp(dry[0].numel(), fc)
        self.out_features: int = fc[-1]

    def _wrap_azimuth(self, x: torch.Tensor) -> torch.Tensor:
        """Circular padding of the azimuth (last) axis; the conv pads the polar axis."""
        p = self.padding
        if p == 0 or not self.circular_azimuth:
            return x
        return torch.cat((x[..., -p:], x, x[..., :p]), dim=-1)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The conv output ``(*batch, C', H', W')`` before flattening, ReLU applied."""
        batch = x.shape[:-3]
        x = x.reshape(-1, *x.shape[-3:])
        dtype = compute_dtype(x.device.type)
        # Counts become shares in the compute dtype directly (in bf16: the float32 shares, cast).
        x = x.to(dtype) if x.is_floating_point() else shares_from_counts(x, dtype)
        for conv in self.convs:
            x = F.relu(conv(self._wrap_azimuth(x)))
        return x.reshape(*batch, *x.shape[1:])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(*batch, C, H, W) -> (*batch, out_features)``."""
        return self.fc(self.features(x).flatten(-3))


class TModule(nn.Module):
    """Per-step fully connected layers, an LSTM over the N steps, and a last FC layer.

    Reads the pose history ``(N, 6)``, oldest step first; the LSTM's hidden state after the
    newest step goes through the last layer.

    Args:
        in_shape: ``(N, F)`` of one history (``F`` = 6 pose-change components).
        fc: sizes of the per-step layers before the LSTM.
        lstm_hidden: the LSTM's hidden size.
        out: size of the layer after the LSTM (``out_features``).
    """

    in_key: ClassVar[str] = "pose_history"

    def __init__(
        self,
        in_shape: Sequence[int],
        fc: Sequence[int] = (64, 128),
        lstm_hidden: int = 96,
        out: int = 64,
    ) -> None:
        super().__init__()
        self.in_shape = _ints(in_shape, "TModule in_shape")
        if len(self.in_shape) != 2:
            raise ValueError(f"TModule in_shape must be (N, F), got {self.in_shape}")
        fc = _ints(fc, "TModule fc")
        (lstm_hidden,) = _ints(lstm_hidden, "TModule lstm_hidden")
        (out,) = _ints(out, "TModule out")
        self.fc = mlp(self.in_shape[1], fc)
        self.lstm = nn.LSTM(fc[-1] if fc else self.in_shape[1], lstm_hidden, batch_first=True)
        self.head = mlp(lstm_hidden, (out,))
        self.out_features: int = out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(*batch, N, F) -> (*batch, out_features)``."""
        batch = x.shape[:-2]
        x = self.fc(x.reshape(-1, *x.shape[-2:]))
        _, (hidden, _) = self.lstm(x)
        return self.head(hidden[-1]).reshape(*batch, self.out_features)
