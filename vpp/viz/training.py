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

import matplotlib
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from vpp.envs.keys import KEYS

__all__ = ["plot_coverage_curves"]

_PANELS = (
    (KEYS.roi_observable, "ROI coverage (observable)"),
    (KEYS.occupied_observable, "occupied coverage (observable)"),
)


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
    names = list(curves)
    # four policies per legend row, two where the labels are long (a checkpoint's frames and run)
    columns = 4 if max(map(len, names), default=0) <= 30 else 2
    legend_rows = -(-len(names) // columns)
    height = 4.6 + 0.25 * legend_rows
    fig = Figure(figsize=(10, height))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(_PANELS))
    colors = _colors(len(names))
    finals: dict[str, list[str]] = {name: [] for name in names}
    for ax, (key, label) in zip(axes, _PANELS, strict=True):
        for name, color in zip(names, colors, strict=True):
            values = curves[name][key].to(torch.float64)
            x = torch.arange(1, values.shape[1] + 1)
            final = _mean_band(ax, x, values, name, clamp=(0.0, 1.0), color=color)
            finals[name].append(f"{final:.2f}")
        ax.set_ylim(0, 1)
        _label(ax, "step", label, legend=False)
    # One legend under both panels (inside, the rising curves of many policies hide it):
    # each policy with its final ROI / occupied coverage.
    handles = axes[0].get_lines()
    labels = [f"{name} ({' / '.join(values)})" for name, values in finals.items()]
    fig.legend(handles, labels, loc="lower center", ncol=min(columns, len(labels)), fontsize="small", frameon=False)
    return _finish(fig, title, path, bottom=(0.25 + 0.19 * legend_rows) / height)


def _colors(count: int) -> list:
    """``count`` distinguishable line colours: matplotlib's ten (its default cycle), or its
    twenty where more curves share a panel (the ten would repeat)."""
    cmap = matplotlib.colormaps["tab10" if count <= 10 else "tab20"]
    return [cmap(i % cmap.N) for i in range(count)]


def _mean_band(
    ax, x: torch.Tensor, values: torch.Tensor, name: str, clamp: tuple[float, float] | None = None, color=None
) -> float:
    """The mean over episodes ``(episodes, len(x))`` and its 95 % band (clipped to
    ``clamp``); returns the last mean."""
    mean = values.mean(0)
    half = 1.96 * values.std(0, unbiased=values.shape[0] > 1) / max(1, values.shape[0]) ** 0.5
    low, high = mean - half, mean + half
    if clamp is not None:
        low, high = low.clamp(*clamp), high.clamp(*clamp)
    (line,) = ax.plot(x, mean, label=f"{name} ({float(mean[-1]):.2f})", color=color)
    ax.fill_between(x, low, high, alpha=0.2, color=line.get_color())
    return float(mean[-1])


def _label(ax, xlabel: str, ylabel: str, legend: bool = True) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if legend:
        ax.legend(loc="lower right")


def _finish(fig: Figure, title: str | None, path: str | Path | None, bottom: float = 0.0) -> Figure:
    """Title, layout (above ``bottom``, a share of the figure left free) and the PNG."""
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, bottom, 1, 1))
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


_FRUIT_PANELS = (
    ("fruit_covered_volume", "covered fruit volume"),
    ("fruit_roi_percentage", "fruits found (within 0.20 m)"),
    ("fruit_true_roi_keys", "true ROI cells"),
)


def plot_fruit_curves(
    curves: Mapping[str, Mapping[str, torch.Tensor]],
    path: str | Path | None = None,
    title: str | None = None,
    time_limit: float | None = None,
) -> Figure:
    """The paper's Fig. 7b-d: fruit metrics against simulated time (top row) and against
    steps (bottom row), mean over trials with a 95 % band, per policy.

    Args:
        curves: per policy, ``sim_time`` and the ``fruit_*`` tensors ``(trials, steps)``
            (:func:`vpp.evaluation.run_episodes` with ``fruits=True`` in the arm env).
            Against time, each trial is read as a step function of its own clock and
            sampled on a common grid (up to ``time_limit`` seconds, default the longest
            clock).
    """
    fig = Figure(figsize=(13, 7.5))
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, len(_FRUIT_PANELS))
    end = max(float(c["sim_time"].max()) for c in curves.values()) if time_limit is None else float(time_limit)
    grid = torch.linspace(0.0, max(end, 1e-6), 200, dtype=torch.float64)
    for column, (key, label) in enumerate(_FRUIT_PANELS):
        by_time, by_step = axes[0, column], axes[1, column]
        for (name, by_key), color in zip(curves.items(), _colors(len(curves)), strict=True):
            clock, values = by_key["sim_time"].to(torch.float64), by_key[key].to(torch.float64)
            # the value of the last step taken by each grid time (0 before the first)
            index = torch.searchsorted(clock.contiguous(), grid.expand(clock.shape[0], -1).contiguous(), right=True) - 1
            sampled = torch.where(index >= 0, values.gather(1, index.clamp(min=0)), torch.zeros_like(grid))
            _mean_band(by_time, grid, sampled, name, color=color)
            _mean_band(by_step, torch.arange(1, values.shape[1] + 1), values, name, color=color)
        _label(by_time, "simulated time (s)", label)
        _label(by_step, "step", label)
    return _finish(fig, title, path)
