"""Evaluation: episodes, metrics and comparisons of policies on the same scenes."""

from vpp.evaluation.episodes import coverage_curves

__all__ = ["coverage_curves"]
