"""The segment-histogram kernel against its torch reference, and the reference's exit distances."""

from __future__ import annotations

from collections.abc import Callable

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from vpp.sensor.kernels import segment_histogram
from vpp.sensor.traversal import segment_histogram_reference, traverse
from vpp.world import GridGeometry
from vpp.world.belief import CODE_MAX, KNOWN_BIT

GEOMETRY = GridGeometry((0.1, -0.2, 0.05), 0.05, (20, 16, 12))


def _rays(gen: torch.Generator, geometry: GridGeometry, batch: int, rays: int, spread: float):
    """Origins around the grid's centre (``spread`` 1: inside it, more: some outside) and unit directions."""
    size = torch.tensor(geometry.size, dtype=torch.float64)
    lower = torch.tensor(geometry.origin, dtype=torch.float64)
    origins = lower + size * (0.5 + (torch.rand(batch, 3, generator=gen, dtype=torch.float64) - 0.5) * spread)
    dirs = torch.randn(batch, rays, 3, generator=gen, dtype=torch.float64)
    return origins, dirs / dirs.norm(dim=-1, keepdim=True)


def _on(device: str) -> Callable[[torch.Tensor | None], torch.Tensor | None]:
    """Moves a tensor (or ``None``) to ``device``: the kernel runs there, the reference on the CPU."""
    return lambda t: None if t is None else t.to(device)


def _cells(gen: torch.Generator, batch: int, n: int, codes: bool) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Random ideal packed cells (labels with random known flags) or random probabilistic codes."""
    pad = (n + 3) // 4 * 4
    if codes:
        occ = torch.randint(0, CODE_MAX + 1, (batch, pad), generator=gen).to(torch.uint8)
        occ[torch.rand(batch, pad, generator=gen) < 0.3] = 0  # never observed
        roi = torch.randint(0, CODE_MAX + 1, (batch, pad), generator=gen).to(torch.uint8)
        return occ, roi
    labels = torch.randint(0, 4, (batch, pad), generator=gen).to(torch.uint8)
    known = torch.rand(batch, pad, generator=gen) < 0.6
    return torch.where(known, labels | KNOWN_BIT, labels), None


@settings(max_examples=12, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    codes=st.booleans(),
    spread=st.sampled_from([1.0, 2.0]),
    segments=st.integers(1, 6),
    max_distance=st.floats(0.05, 1.5),
)
def test_kernel_equals_reference(seed, codes, spread, segments, max_distance, device):
    gen = torch.Generator().manual_seed(seed)
    batch, rays = 3, 64
    cells, roi = _cells(gen, batch, GEOMETRY.num_cells, codes)
    origins, dirs = _rays(gen, GEOMETRY, batch, rays, spread)
    on = _on(device)
    before = cells.clone()
    got = segment_histogram(on(cells), GEOMETRY, on(origins), on(dirs), max_distance, segments, roi_codes=on(roi))
    want = segment_histogram_reference(cells, GEOMETRY, origins, dirs, max_distance, segments, roi_codes=roi)
    assert got.dtype == torch.int32 and got.shape == (batch, rays, segments, 4)
    assert torch.equal(got.cpu(), want)
    assert torch.equal(cells, before)  # read only


def test_axis_aligned_rays_and_float32_inputs(device):
    """Rays along the grid axes from cell corners (ties everywhere) still agree, and float32 is accepted."""
    gen = torch.Generator().manual_seed(3)
    cells, _ = _cells(gen, 2, GEOMETRY.num_cells, codes=False)
    axes = torch.tensor([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=torch.float32)
    dirs = torch.cat((axes, torch.nn.functional.normalize(torch.tensor([[1.0, 1.0, 0.0], [1.0, -1.0, 1.0]]))))
    dirs = dirs.expand(2, -1, -1).contiguous()
    corner = torch.tensor(GEOMETRY.origin) + 0.05 * torch.tensor([[10.0, 8.0, 6.0], [0.0, 0.0, 0.0]])
    on = _on(device)
    got = segment_histogram(on(cells), GEOMETRY, on(corner), on(dirs), 0.8, 3)
    assert torch.equal(got.cpu(), segment_histogram_reference(cells, GEOMETRY, corner, dirs, 0.8, 3))


def test_hand_counted_row(device):
    """A 4-cell row of 1 m cells, a ray from the first cell's centre to 2.2 m, two segments of 1.1 m."""
    geometry = GridGeometry((0.0, 0.0, 0.0), 1.0, (4, 1, 1))
    cells = torch.tensor([[0x81, 0x83, 0x02, 0x82]], dtype=torch.uint8)  # free, ROI, unknown, occupied
    origin = torch.tensor([[0.5, 0.5, 0.5]])
    direction = torch.tensor([[[1.0, 0.0, 0.0]]])
    # Cells 0 (mid 0.25 m) and 1 (mid 1.0 m) in segment 0; cell 2 (1.5 .. 2.2 m, mid 1.85 m) in segment 1.
    expected = torch.tensor([[[[0, 1, 0, 1], [1, 0, 0, 0]]]], dtype=torch.int32)
    assert torch.equal(segment_histogram_reference(cells, geometry, origin, direction, 2.2, 2), expected)
    on = _on(device)
    assert torch.equal(segment_histogram(on(cells), geometry, on(origin), on(direction), 2.2, 2).cpu(), expected)
    # Looking away from the grid from outside it: nothing.
    outside = torch.tensor([[-1.0, 0.5, 0.5]])
    assert segment_histogram(on(cells), geometry, on(outside), on(-direction), 2.2, 2).sum() == 0


def test_traversal_exit_distances():
    gen = torch.Generator().manual_seed(1)
    origins, dirs = _rays(gen, GEOMETRY, 2, 16, 1.6)
    t = traverse(GEOMETRY, origins.unsqueeze(1), dirs, 0.6)
    assert (t.t_exit >= t.t_enter).all() and (t.t_exit <= 0.6).all()
    same_ray = (t.env[1:] == t.env[:-1]) & (t.ray[1:] == t.ray[:-1])
    assert torch.equal(t.t_exit[:-1][same_ray], t.t_enter[1:][same_ray])  # each cell is left where the next is entered


def test_rejects_bad_inputs():
    cells = torch.zeros(1, GEOMETRY.num_cells, dtype=torch.uint8)
    origin, dirs = torch.zeros(1, 3), torch.tensor([[[1.0, 0.0, 0.0]]])
    with pytest.raises(ValueError, match="max_distance"):
        segment_histogram(cells, GEOMETRY, origin, dirs, 0.0, 2)
    with pytest.raises(ValueError, match="cells"):
        segment_histogram(cells[:, :8], GEOMETRY, origin, dirs, 1.0, 2)
    with pytest.raises(ValueError, match="roi_codes"):
        segment_histogram(cells, GEOMETRY, origin, dirs, 1.0, 2, roi_codes=cells.to(torch.int32))
