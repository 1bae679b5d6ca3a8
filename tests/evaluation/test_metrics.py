"""Coverage metrics and confidence intervals on hand-built data."""

from __future__ import annotations

import math

import pytest
import torch

from vpp.evaluation.metrics import area_over_time, area_under_curve, mean_ci
from vpp.evaluation.runner import summarise


def test_mean_ci_matches_the_student_t_interval():
    values = torch.tensor([0.1, 0.3, 0.5, 0.7])
    mean, half = mean_ci(values)
    sem = values.double().std(unbiased=True).item() / 2
    assert mean == pytest.approx(0.4)
    assert half == pytest.approx(3.182446 * sem, rel=1e-5)  # t(0.975, 3)
    assert mean_ci(torch.tensor([0.5])) == (0.5, 0.0)
    with pytest.raises(ValueError):
        mean_ci(torch.tensor([]))


def test_area_under_curve_is_normalised():
    curves = torch.tensor([[1.0, 1.0, 1.0], [0.0, 0.0, 1.0], [0.0, 1.0, 1.0]])
    torch.testing.assert_close(area_under_curve(curves), torch.tensor([1.0, 0.25, 0.75], dtype=torch.float64))


def test_summarise_hand_built_records():
    steps = torch.linspace(0, 1, 5)
    records = {
        "roi_observable": torch.stack((steps, steps / 2)),
        "occupied_observable": torch.stack((steps, steps)),
        "roi": torch.stack((steps, steps)) * 0.9,
        "occupied": torch.stack((steps, steps)) * 0.8,
        "new_free": torch.ones(2, 5),
        "collision": torch.tensor([[True, False, False, False, False], [False] * 5]),
        "path_length": torch.tensor([[0.2, 0.4, 0.6, 0.8, 1.0], [0.0, 0.2, 0.2, 0.4, 0.6]]),
        "decision_ms": torch.full((2, 5), 2.0),
    }
    s = summarise(records)
    assert s["roi_coverage"] == pytest.approx(0.75)
    assert s["roi_coverage_ci"] == pytest.approx(12.7062 * (0.25 * math.sqrt(2)) / math.sqrt(2), rel=1e-4)
    assert s["roi_auc"] == pytest.approx((0.5 + 0.25) / 2)
    assert s["occupied_coverage"] == pytest.approx(1.0) and s["occupied_coverage_ci"] == 0.0
    assert s["collisions"] == 0.5 and s["path_length_m"] == pytest.approx(0.8) and s["free_cells"] == 5.0


def test_area_over_time_counts_each_value_from_its_step_to_the_next_within_the_budget():
    # trial 1: 0.5 from 10 s, refused steps (no time) then 1.0 from 60 s; trial 2 runs past the budget
    values = torch.tensor([[0.5, 0.5, 1.0], [0.2, 0.6, 0.9]])
    times = torch.tensor([[10.0, 10.0, 60.0], [40.0, 100.0, 130.0]])
    area = area_over_time(values, times, 120.0)
    torch.testing.assert_close(
        area, torch.tensor([(0.5 * 50 + 1.0 * 60) / 120, (0.2 * 60 + 0.6 * 20) / 120], dtype=torch.float64)
    )
    with pytest.raises(ValueError, match="budget"):
        area_over_time(values, times, 0.0)


def test_summarise_reads_fruit_metrics_over_simulated_time_with_a_budget():
    steps = torch.linspace(0, 1, 4)
    records = {
        "roi_observable": torch.stack((steps, steps)),
        "occupied_observable": torch.stack((steps, steps)),
        "roi": torch.stack((steps, steps)),
        "occupied": torch.stack((steps, steps)),
        "new_free": torch.ones(2, 4),
        "collision": torch.zeros(2, 4, dtype=torch.bool),
        "path_length": torch.zeros(2, 4),
        "decision_ms": torch.ones(2, 4),
        "sim_time": torch.tensor([[30.0, 60.0, 90.0, 120.0], [0.0, 0.0, 60.0, 120.0]]),
        "fruit_covered_volume": torch.tensor([[0.0, 0.5, 0.5, 1.0], [0.2, 0.2, 0.4, 0.4]]),
    }
    assert "fruit_covered_volume_time_auc" not in summarise(records)  # no budget: no time axis
    s = summarise(records, time_budget=120.0)
    # trial 1: 0.5 over 60-90 s and 0.5 over 90-120 s = 0.25; trial 2: 0.2 over 0-60 s, 0.4 over 60-120 s = 0.3
    assert s["fruit_covered_volume_time_auc"] == pytest.approx(0.275)
    assert s["fruit_covered_volume"] == pytest.approx(0.7)
