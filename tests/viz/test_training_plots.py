"""Fig. 7b-d: fruit metrics against simulated time (each trial a step function of its clock) and steps."""

from __future__ import annotations

import numpy as np
import torch

from vpp.viz import plot_coverage_curves, plot_fruit_curves


def test_trials_are_sampled_as_step_functions_of_their_own_clock(tmp_path):
    trial = {
        "sim_time": torch.tensor([[1.0, 2.0, 4.0], [2.0, 3.0, 4.0]]),
        "fruit_covered_volume": torch.tensor([[0.2, 0.4, 0.6], [0.1, 0.3, 0.5]]),
        "fruit_roi_percentage": torch.tensor([[0.5, 0.5, 1.0], [0.0, 0.5, 0.5]]),
        "fruit_true_roi_keys": torch.tensor([[10.0, 20.0, 30.0], [0.0, 5.0, 50.0]]),
    }
    fig = plot_fruit_curves({"planner": trial}, tmp_path / "fruits.png")
    x, y = (np.asarray(v) for v in fig.axes[0].lines[0].get_data())
    at = lambda t: float(y[np.searchsorted(x, t, side="right") - 1])  # noqa: E731
    assert at(0.5) == 0.0  # before either trial's first step
    assert abs(at(1.5) - 0.1) < 1e-6  # trial 0 at 0.2, trial 1 not started: the mean
    assert abs(at(2.5) - (0.4 + 0.1) / 2) < 1e-6
    assert abs(float(y[-1]) - 0.55) < 1e-6
    # the bottom row: against steps, the plain mean per step
    steps, by_step = (np.asarray(v) for v in fig.axes[3].lines[0].get_data())
    assert steps.tolist() == [1, 2, 3] and np.allclose(by_step, [0.15, 0.35, 0.55])
    assert fig.axes[3].get_xlabel() == "step"
    assert (tmp_path / "fruits.png").stat().st_size > 5_000


def test_many_policies_get_distinct_colours_and_a_legend_inside_the_figure(tmp_path):
    # the Results page's default-task table: 16 rows, some labels 60 characters long
    curves = {
        f"learned (eps 0.15), masked, {n:,} frames, run ref450k": {
            "roi_observable": torch.rand(3, 10).cumsum(1) / 10,
            "occupied_observable": torch.rand(3, 10).cumsum(1) / 10,
        }
        for n in range(16)
    }
    fig = plot_coverage_curves(curves, tmp_path / "coverage.png")
    colours = {line.get_color() for line in fig.axes[0].get_lines()}
    assert len(colours) == 16
    renderer = fig.canvas.get_renderer()
    legend, figure = fig.legends[0].get_window_extent(renderer), fig.bbox
    assert figure.x0 <= legend.x0 and legend.x1 <= figure.x1 and figure.y0 <= legend.y0
    # the legend stays below the panels
    assert legend.y1 <= min(ax.get_window_extent(renderer).y0 for ax in fig.axes)
