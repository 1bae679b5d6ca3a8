"""Run every kernel test on each device this machine has.

A test that takes a ``device`` argument is collected once per entry of :data:`DEVICES`:
on the CPU everywhere, and on CUDA too where a GPU is present. So a CPU-only machine
reports no skipped CUDA tests, and a GPU machine runs the same checks on both. For
example, ``def test_cast(device): ...`` is collected as ``test_cast[cpu]`` and, on a GPU
machine, ``test_cast[cuda]``.
"""

from __future__ import annotations

import pytest
import torch

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    # A hook rather than a fixture: hypothesis tests may not take function-scoped fixtures.
    if "device" in metafunc.fixturenames:
        metafunc.parametrize("device", DEVICES)
