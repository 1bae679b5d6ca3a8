"""Coverage against step for several policies, mean with a 95 % band (the paper's Fig. 6).

>>> import torch
>>> fig = plot_coverage_curves({"random": {"roi_observable": torch.rand(3, 10).cumsum(1) / 10,
...                                        "occupied_observable": torch.rand(3, 10).cumsum(1) / 10}})
>>> len(fig.axes)
2
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["plot_coverage_curves"]

_PANELS = (("roi_observable", "ROI coverage (observable)"), ("occupied_observable", "occupied coverage (observable)"))


def plot_coverage_curves(
    curves: Mapping[str, Mapping[str, torch.Tensor]], path: str | Path | None = None, title: str | None = None
) -> Figure:
    """One panel per coverage kind; per policy the mean over episodes and a 95 % band.

    Args:
        curves: per policy name, coverage tensors ``(episodes, steps)`` by key
            (``roi_observable``, ``occupied_observable``), as
            :func:`vpp.evaluation.run_episodes` records them.
        path: write a PNG there.
        title: the figure's title.
    """
    fig = Figure(figsize=(10, 4))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(_PANELS))
    for ax, (key, label) in zip(axes, _PANELS, strict=True):
        for name, by_key in curves.items():
            values = by_key[key].to(torch.float64)
            mean = values.mean(0)
            half = 1.96 * values.std(0, unbiased=values.shape[0] > 1) / max(1, values.shape[0]) ** 0.5
            steps = torch.arange(1, mean.numel() + 1)
            ax.plot(steps, mean, label=f"{name} ({float(mean[-1]):.2f})")
            ax.fill_between(steps, (mean - half).clamp(0, 1), (mean + half).clamp(0, 1), alpha=0.2)
        ax.set_xlabel("step")
        ax.set_ylabel(label)
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
