"""Huge-page backed allocations are ordinary zeroed tensors, with the kernel's hint taken."""

from __future__ import annotations

import sys

import pytest
import torch

from vpp.world.memory import _madvise_huge, zeros_huge


def test_zeros_huge_is_zeros():
    t = zeros_huge((3, 5 << 20), torch.uint8, "cpu")
    assert t.shape == (3, 5 << 20) and t.dtype == torch.uint8 and int(t.count_nonzero()) == 0
    small = zeros_huge((7,), torch.int16, "cpu")
    assert small.tolist() == [0] * 7


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="madvise is Linux-only")
def test_madvise_accepts_a_tensor_range():
    t = torch.empty(8 << 20, dtype=torch.uint8)
    assert _madvise_huge(t)
