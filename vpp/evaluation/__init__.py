"""Evaluation: episodes, metrics and comparisons of policies on the same scenes."""

from vpp.evaluation.metrics import area_under_curve, mean_ci
from vpp.evaluation.runner import run_episodes, summarise, write_results

__all__ = ["area_under_curve", "mean_ci", "run_episodes", "summarise", "write_results"]
