"""Change a grid's units and resolution, and crop it to its content.

:func:`resample` maps each target cell to the highest label code among the source cells it
overlaps (ROI > OCCUPIED > FREE > UNKNOWN), so nothing solid is lost when coarsening: a
thin stem of 1.3 mm voxels still blocks its 1 cm cell. The target origin is a multiple of
the target resolution, like :func:`vpp.world.io.voxelize`'s, so results stamp into a world.

>>> from vpp.world.grid import GridGeometry, LabelGrid
>>> fine = LabelGrid.empty(GridGeometry((0.0, 0.0, 0.0), 0.25, (8, 8, 8)))
>>> fine.labels[3, 3, 3] = int(Label.OCCUPIED)
>>> coarse = resample(fine, resolution=1.0)
>>> coarse.geometry.shape, coarse.cells_with(Label.OCCUPIED).tolist()
((2, 2, 2), [[0, 0, 0]])
>>> crop(coarse).geometry.shape
(1, 1, 1)
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

from vpp.world.grid import GridGeometry, LabelGrid
from vpp.world.labels import SOLID_LABELS, Label

__all__ = ["crop", "resample"]

# Overlaps thinner than this fraction of a source cell do not count: cells that merely touch
# (equal boundaries, up to rounding) are not neighbours' content.
_TOL = 1e-6


def resample(grid: LabelGrid, resolution: float, scale: float = 1.0, samples: int | None = None) -> LabelGrid:
    """Scale the grid's coordinates by ``scale`` (units to metres), then resample to ``resolution``.

    Each target cell takes the highest label of the source cells that fall into it (so
    solids stay solid). The target covers the whole scaled source grid, from a multiple of
    ``resolution``.

    Args:
        grid: the source grid.
        resolution: target cell edge, in metres.
        scale: factor from the source's units to metres (0.0254 for a file in inches).
        samples: how "falls into" is decided. ``None``: a source cell counts in every target
            cell its volume overlaps (the most conservative; content on a cell boundary lands
            on both sides). ``k``: nearest-neighbour at ``k`` points per source cell edge
            (``k**3`` per cell): a source cell counts where one of its points lands, and a
            target cell no point reaches takes the source cell at its centre. ``samples=2``
            reproduces the reference implementation's VG07_6 plant at 1 cm.

    >>> plant = read_binvox("VG07_6.binvox")  # doctest: +SKIP
    >>> plant_1cm = crop(resample(plant, 0.01, scale=0.0254))  # the file is in inches  # doctest: +SKIP
    """
    if not (math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resample: resolution must be a positive number of metres, got {resolution!r}")
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"resample: scale must be a positive number, got {scale!r}")
    if samples is not None and int(samples) < 1:
        raise ValueError(f"resample: samples must be None or a positive integer, got {samples!r}")
    src = grid.labels.cpu().numpy()
    step = grid.geometry.resolution * scale
    origin = np.asarray(grid.geometry.origin, dtype=np.float64) * scale
    lower, shape = [], []
    for axis in range(3):
        start = origin[axis]
        stop = start + src.shape[axis] * step
        if samples is None:
            # Every target cell the source overlaps (relative slack: 4.0 / 0.01 is 400 cells, not 401).
            first = math.floor(start / resolution + _TOL * step / resolution)
            last = math.ceil(stop / resolution - _TOL * step / resolution) - 1
            targets = np.arange(first, max(last, first) + 1, dtype=np.int64)
            lo, hi = _overlap_ranges(targets, src.shape[axis], start, step, resolution)
        else:
            k = int(samples)
            # Every target cell that holds a sample point or whose centre lies in the source.
            first = min(math.floor((start + 0.5 / k * step) / resolution), math.ceil(start / resolution - 0.5))
            last = max(math.floor((stop - 0.5 / k * step) / resolution), math.ceil(stop / resolution - 0.5) - 1)
            targets = np.arange(first, max(last, first) + 1, dtype=np.int64)
            lo, hi = _sample_ranges(targets, src.shape[axis], start, step, resolution, k)
        src = _pool_axis(src, axis, lo, hi)
        lower.append(first)
        shape.append(src.shape[axis])
    geometry = GridGeometry(tuple(v * resolution for v in lower), resolution, tuple(shape))  # type: ignore[arg-type]
    return LabelGrid(torch.from_numpy(np.ascontiguousarray(src)), geometry)


def crop(grid: LabelGrid, labels: Sequence[Label] = SOLID_LABELS, pad: int = 0) -> LabelGrid:
    """The smallest sub-grid holding every cell with one of ``labels``, grown by ``pad`` cells.

    Padding beyond the grid is filled with ``FREE``. Raises ``ValueError`` when no cell has
    one of ``labels``.
    """
    arr = grid.labels.cpu().numpy()
    mask = np.isin(arr, [int(v) for v in labels])
    if not mask.any():
        raise ValueError(f"crop: no cell with labels {[Label(v).name for v in labels]}")
    lo, hi = [], []
    for axis in range(3):
        hit = np.flatnonzero(mask.any(axis=tuple(a for a in range(3) if a != axis)))
        lo.append(int(hit[0]) - pad)
        hi.append(int(hit[-1]) + 1 + pad)
    shape = tuple(b - a for a, b in zip(lo, hi, strict=True))
    out = np.full(shape, int(Label.FREE), dtype=np.uint8)
    src = tuple(slice(max(a, 0), min(b, n)) for a, b, n in zip(lo, hi, arr.shape, strict=True))
    dst = tuple(slice(s.start - a, s.stop - a) for s, a in zip(src, lo, strict=True))
    out[dst] = arr[src]
    res = grid.geometry.resolution
    origin = tuple(o + a * res for o, a in zip(grid.geometry.origin, lo, strict=True))
    return LabelGrid(torch.from_numpy(out), GridGeometry(origin, res, shape))  # type: ignore[arg-type]


def _overlap_ranges(
    targets: np.ndarray, n: int, start: float, step: float, resolution: float
) -> tuple[np.ndarray, np.ndarray]:
    """First and last source cell overlapping each target cell along one axis.

    Source cell ``i`` spans ``start + [i, i + 1) * step``; target ``t`` spans ``[t, t + 1) * resolution``.
    """
    t = targets.astype(np.float64)
    lo = np.floor((t * resolution - start) / step + _TOL).astype(np.int64)
    hi = np.ceil(((t + 1) * resolution - start) / step - _TOL).astype(np.int64) - 1
    lo = lo.clip(0, n - 1)
    return lo, np.maximum(hi.clip(0, n - 1), lo)


def _sample_ranges(
    targets: np.ndarray, n: int, start: float, step: float, resolution: float, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """First and last source cell with a sample point in each target cell (or the one at its centre)."""
    cells = np.arange(n, dtype=np.float64)
    # Targets of each source cell's first and last sample; both grow with the cell index.
    first = np.floor((start + (cells + 0.5 / k) * step) / resolution).astype(np.int64)
    last = np.floor((start + (cells + 1 - 0.5 / k) * step) / resolution).astype(np.int64)
    lo = np.searchsorted(last, targets, side="left")
    hi = np.searchsorted(first, targets, side="right") - 1
    centre = np.floor(((targets + 0.5) * resolution - start) / step).astype(np.int64).clip(0, n - 1)
    empty = lo > hi
    lo = np.where(empty, centre, np.minimum(lo, centre)).clip(0, n - 1)
    hi = np.where(empty, centre, np.maximum(hi, centre)).clip(0, n - 1)
    return lo, hi


def _pool_axis(src: np.ndarray, axis: int, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Target ``t`` along ``axis`` = max of source cells ``lo[t]..hi[t]`` (inclusive).

    Taking the max axis by axis equals the max over the 3-D set, which is a product of ranges.
    """
    out = np.take(src, lo, axis=axis)
    for offset in range(1, int((hi - lo).max()) + 1):
        np.maximum(out, np.take(src, np.minimum(lo + offset, hi), axis=axis), out=out)
    return out
