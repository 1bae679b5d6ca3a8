"""Fig. 7b-d: fruit metrics against simulated time (each trial a step function of its clock) and steps."""

from __future__ import annotations

import numpy as np
import torch

from vpp.viz import plot_fruit_curves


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
