"""Exact traversal: the torch reference against a brute-force slab test of every cell,
and the Warp kernel against the torch reference."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from vpp.sensor.kernels import cast_rays, pack_labels
from vpp.sensor.traversal import traverse
from vpp.world import GridGeometry, Label


def brute_force_cells(geometry: GridGeometry, origin: torch.Tensor, direction: torch.Tensor, length: float):
    """Cells whose interior the segment crosses (positive length), with entry distances.

    Every cell of the grid is slab-tested against the segment; no stepping is involved.
    """
    res = geometry.resolution
    o = (origin.double() - torch.tensor(geometry.origin, dtype=torch.float64)) / res
    d = direction.double()
    cells = torch.stack(
        torch.meshgrid(*[torch.arange(n, dtype=torch.float64) for n in geometry.shape], indexing="ij"), dim=-1
    ).reshape(-1, 3)
    lo, hi = cells, cells + 1
    with torch.no_grad():
        ta = torch.where(d != 0, (lo - o) / d, torch.where((o >= lo) & (o < hi), -math.inf, math.inf))
        tb = torch.where(d != 0, (hi - o) / d, torch.where((o >= lo) & (o < hi), math.inf, -math.inf))
    t_in = torch.minimum(ta, tb).amax(dim=-1).clamp(min=0.0)
    t_out = torch.minimum(torch.maximum(ta, tb).amin(dim=-1), torch.tensor(length / res, dtype=torch.float64))
    crossed = t_in < t_out
    flat = torch.nonzero(crossed).squeeze(-1)
    order = torch.argsort(t_in[flat])
    return flat[order], t_in[flat][order] * res, (t_out[flat][order] - t_in[flat][order]) * res


def random_rays(gen: torch.Generator, geometry: GridGeometry, batch: int, rays: int, inside: bool = True):
    size = torch.tensor(geometry.size, dtype=torch.float64)
    lower = torch.tensor(geometry.origin, dtype=torch.float64)
    spread = 1.0 if inside else 1.6
    origins = lower + size * (0.5 + (torch.rand(batch, 3, generator=gen, dtype=torch.float64) - 0.5) * spread)
    dirs = torch.randn(batch, rays, 3, generator=gen, dtype=torch.float64)
    return origins, dirs / dirs.norm(dim=-1, keepdim=True)


def random_world(gen: torch.Generator, shape: tuple[int, int, int], batch: int, solid: float) -> torch.Tensor:
    u = torch.rand(batch, *shape, generator=gen)
    labels = torch.full((batch, *shape), int(Label.FREE), dtype=torch.uint8)
    labels[u < solid] = Label.OCCUPIED
    labels[u < solid / 3] = Label.ROI
    return labels


grids = st.tuples(st.integers(1, 9), st.integers(1, 9), st.integers(1, 9))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), shape=grids, res=st.sampled_from([0.01, 0.05, 0.3]), inside=st.booleans())
def test_reference_traversal_equals_brute_force(seed, shape, res, inside):
    gen = torch.Generator().manual_seed(seed)
    geometry = GridGeometry((-0.7, 0.2, 0.0), res, shape)
    origins, dirs = random_rays(gen, geometry, batch=2, rays=6, inside=inside)
    length = float(torch.rand(1, generator=gen)) * 1.5 * max(geometry.size)
    t = traverse(geometry, origins.unsqueeze(1), dirs, length)
    for b in range(2):
        for r in range(6):
            mine = (t.env == b) & (t.ray == r)
            expected, t_in, seg = brute_force_cells(geometry, origins[b], dirs[b, r], length)
            # The traversal may also list zero-length cells at exact edge crossings; the
            # brute force only lists cells the segment crosses with positive length.
            got = t.flat[mine]
            positive = expected[seg > 1e-12]
            assert set(positive.tolist()) <= set(got.tolist())
            assert set(got.tolist()) <= set(expected.tolist()) | _touching(got, t.t_enter[mine])
            torch.testing.assert_close(t.t_enter[mine][: len(t_in)], t_in[: int(mine.sum())], rtol=0, atol=1e-9)


def _touching(flat: torch.Tensor, t_enter: torch.Tensor) -> set[int]:
    """Cells the traversal visits for zero length (left at the same distance they were entered)."""
    if flat.numel() < 2:
        return set()
    zero = torch.nonzero(t_enter[1:] - t_enter[:-1] <= 1e-12).squeeze(-1)
    return set(flat[zero].tolist())


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), shape=grids, solid=st.sampled_from([0.0, 0.05, 0.3]))
def test_reference_stops_at_first_solid_cell(seed, shape, solid):
    gen = torch.Generator().manual_seed(seed)
    geometry = GridGeometry((0.0, 0.0, 0.0), 0.1, shape)
    labels = random_world(gen, shape, batch=1, solid=solid)
    origins, dirs = random_rays(gen, geometry, batch=1, rays=8)
    t = traverse(geometry, origins.unsqueeze(1), dirs, 5.0, stop=labels >= Label.OCCUPIED)
    flat_labels = labels.reshape(-1)
    for r in range(8):
        mine = t.ray == r
        expected, t_in, _ = brute_force_cells(geometry, origins[0], dirs[0, r], 5.0)
        solid_at = torch.nonzero(flat_labels[expected] >= Label.OCCUPIED).squeeze(-1)
        if solid_at.numel():
            first = int(solid_at[0])
            assert int(t.hit_flat[0, r]) == int(expected[first])
            assert math.isclose(float(t.hit_distance[0, r]), float(t_in[first]), abs_tol=1e-9)
            assert t.flat[mine].tolist() == expected[: first + 1].tolist()
        else:
            assert int(t.hit_flat[0, r]) == -1 and math.isinf(float(t.hit_distance[0, r]))


def test_axis_parallel_and_outside_rays():
    geometry = GridGeometry((0.0, 0.0, 0.0), 1.0, (5, 3, 2))
    o = torch.tensor([[[0.5, 1.5, 0.5]], [[-2.0, 1.5, 0.5]], [[-2.0, 5.0, 0.5]]], dtype=torch.float64)
    d = torch.tensor([[[1.0, 0.0, 0.0]]] * 3, dtype=torch.float64)
    t = traverse(geometry, o, d, 100.0)
    row = [geometry.flat_index(torch.tensor([i, 1, 0])).item() for i in range(5)]
    assert t.flat[t.env == 0].tolist() == row
    assert t.flat[t.env == 1].tolist() == row  # enters from outside at x = 0
    assert t.t_enter[t.env == 1].tolist() == [2.0, 3.0, 4.0, 5.0, 6.0]
    assert (t.env == 2).sum() == 0  # passes beside the grid


# ``atomic``: None marks the device's own way (plain stores on the CPU, atomics on CUDA);
# True forces atomics, which on the CPU tests the CUDA logic. Plain stores on CUDA would
# race, so they are never forced.
ATOMIC = [None, True]


@settings(max_examples=20, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    shape=grids,
    solid=st.sampled_from([0.0, 0.02, 0.2]),
    res=st.sampled_from([0.01, 0.1]),
    atomic=st.sampled_from(ATOMIC),
)
def test_kernel_equals_reference(seed, shape, solid, res, atomic, device):
    gen = torch.Generator().manual_seed(seed)
    geometry = GridGeometry((0.3, -0.2, 0.1), res, shape)
    batch, rays = 3, 17
    labels = random_world(gen, shape, batch, solid)
    origins, dirs = random_rays(gen, geometry, batch, rays, inside=bool(seed % 2))
    length = float(torch.rand(1, generator=gen)) * 2 * max(geometry.size)
    world = pack_labels(labels.to(device))
    cast = cast_rays(world, geometry, origins.to(device), dirs.to(device), length, mark=True, atomic=atomic)
    world = world.cpu()
    ref = traverse(geometry, origins.unsqueeze(1), dirs, length, stop=labels >= Label.OCCUPIED)
    ref_label = torch.where(ref.hit_flat >= 0, labels.reshape(batch, -1).gather(1, ref.hit_flat.clamp(min=0)), 0)
    assert torch.equal(cast.label.cpu(), ref_label.to(torch.uint8))
    torch.testing.assert_close(cast.distance.cpu(), ref.hit_distance, rtol=0, atol=1e-12)
    n = geometry.num_cells
    for b in range(batch):
        visited = torch.unique(ref.flat[ref.env == b])
        marked = torch.nonzero(world[b, :n] >= 0x80).squeeze(-1)
        assert torch.equal(marked, visited)
        expected = torch.bincount(labels.reshape(batch, -1)[b, visited].long(), minlength=4)
        assert cast.new_counts[b].tolist() == expected.tolist()


@pytest.mark.parametrize("atomic", ATOMIC)
def test_kernel_counts_each_cell_once_and_marks_nothing_twice(atomic, device):
    geometry = GridGeometry((0.0, 0.0, 0.0), 0.05, (20, 20, 10))
    labels = torch.full((1, 20, 20, 10), int(Label.FREE), dtype=torch.uint8)
    world = pack_labels(labels.to(device))
    origin = torch.tensor([[0.5, 0.5, 0.25]])
    dirs = torch.tensor([[1.0, 0.3, 0.1]]).expand(1, 50, 3)  # 50 copies of one ray
    dirs = dirs / dirs.norm(dim=-1, keepdim=True)
    first = cast_rays(world, geometry, origin.to(device), dirs.to(device), 2.0, mark=True, atomic=atomic)
    single = traverse(geometry, origin.unsqueeze(1), dirs[:, :1], 2.0)
    assert int(first.new_counts.sum()) == single.flat.numel()
    again = cast_rays(world, geometry, origin.to(device), dirs.to(device), 2.0, mark=True, atomic=atomic)
    assert int(again.new_counts.sum()) == 0


def test_kernel_shares_one_world_without_marking(device):
    geometry = GridGeometry((0.0, 0.0, 0.0), 0.1, (10, 10, 10))
    labels = torch.full((1, 10, 10, 10), int(Label.FREE), dtype=torch.uint8)
    labels[0, 7] = Label.ROI
    world = pack_labels(labels.to(device))
    origins = torch.tensor([[0.05, 0.5, 0.5], [0.25, 0.5, 0.5]], device=device)
    dirs = torch.tensor([[[1.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]]], device=device)
    cast = cast_rays(world, geometry, origins, dirs, 5.0, world_index=torch.zeros(2, dtype=torch.long, device=device))
    torch.testing.assert_close(cast.distance.cpu(), torch.tensor([[0.65], [0.45]], dtype=torch.float64))
    assert cast.label.tolist() == [[3], [3]]
    assert int(cast.new_counts.sum()) == 0 and int((world >= 0x80).sum()) == 0
