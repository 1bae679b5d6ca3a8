"""Summary statistics of evaluation episodes: means with confidence intervals, curve areas.

>>> import torch
>>> mean, half = mean_ci(torch.tensor([0.2, 0.4, 0.6]))
>>> round(mean, 3), round(half, 3)  # Student t with 2 degrees of freedom
(0.4, 0.497)
>>> round(float(area_under_curve(torch.tensor([[0.0, 0.5, 1.0]]))[0]), 3)
0.5
"""

from __future__ import annotations

import math

import torch
from scipy import stats

__all__ = ["area_under_curve", "mean_ci"]


def mean_ci(values: torch.Tensor, confidence: float = 0.95) -> tuple[float, float]:
    """Mean and half-width of its ``confidence`` interval (Student t; 0 for one value)."""
    values = values.reshape(-1).to(torch.float64)
    n = values.numel()
    if n == 0:
        raise ValueError("mean_ci needs at least one value")
    mean = float(values.mean())
    if n == 1:
        return mean, 0.0
    sem = float(values.std(unbiased=True)) / math.sqrt(n)
    return mean, float(stats.t.ppf(0.5 + confidence / 2, df=n - 1)) * sem


def area_under_curve(curves: torch.Tensor) -> torch.Tensor:
    """Normalised area under coverage-vs-step curves ``(episodes, steps)`` (trapezoids; 1 =
    full coverage from the first step)."""
    if curves.shape[-1] < 2:
        return curves[..., -1].to(torch.float64)
    return torch.trapezoid(curves.to(torch.float64), dim=-1) / (curves.shape[-1] - 1)
