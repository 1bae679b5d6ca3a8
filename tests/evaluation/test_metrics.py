"""Coverage metrics and confidence intervals on hand-built data."""

from __future__ import annotations

import math

import pytest
import torch

from vpp.evaluation.metrics import area_under_curve, mean_ci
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
