"""Summary statistics of evaluation episodes: means with confidence intervals, curve areas.

>>> import torch
>>> mean, half = mean_ci(torch.tensor([0.2, 0.4, 0.6]))
>>> round(mean, 3), round(half, 3)  # Student t with 2 degrees of freedom
(0.4, 0.497)
>>> round(float(area_under_curve(torch.tensor([[0.0, 0.5, 1.0]]))[0]), 3)
0.5
>>> # 0.5 found at 30 s, 1.0 at 90 s, a 120-s budget: (0.5 x 60 + 1.0 x 30) / 120
>>> float(area_over_time(torch.tensor([[0.5, 1.0]]), torch.tensor([[30.0, 90.0]]), 120.0)[0])
0.5
"""

from __future__ import annotations

import math

import torch
from scipy import stats

__all__ = ["area_over_time", "area_under_curve", "mean_ci"]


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


def area_over_time(values: torch.Tensor, times: torch.Tensor, budget: float) -> torch.Tensor:
    """Normalised area under metric-vs-simulated-time curves (1 = the whole metric from
    the first second): ``values`` ``(episodes, steps)`` reached at the cumulative
    simulated ``times`` ``(episodes, steps)``, over ``[0, budget]`` seconds.

    A value holds from its step's time to the next step's (a step curve: the metric
    changes when a view comes in), the last one to ``budget``; time past the budget does
    not count. Before the first step's time the metric counts as 0.
    """
    if budget <= 0:
        raise ValueError(f"area_over_time needs a budget > 0 seconds, got {budget}")
    start = times.to(torch.float64).clamp(0.0, budget)
    end = torch.cat((start[:, 1:], torch.full_like(start[:, :1], budget)), dim=1)
    widths = (end - start).clamp(min=0.0)
    return (values.to(torch.float64) * widths).sum(dim=1) / budget


def area_under_curve(curves: torch.Tensor) -> torch.Tensor:
    """Normalised area under coverage-vs-step curves ``(episodes, steps)`` (trapezoids; 1 =
    full coverage from the first step)."""
    if curves.shape[-1] < 2:
        return curves[..., -1].to(torch.float64)
    return torch.trapezoid(curves.to(torch.float64), dim=-1) / (curves.shape[-1] - 1)
