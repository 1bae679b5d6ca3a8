"""binvox v1 voxel files: read into and write from :class:`LabelGrid`.

The layout (https://www.patrickmin.com/binvox/binvox.html): an ASCII header ::

    #binvox 1
    dim d d d
    translate tx ty tz
    scale s
    data

then run-length encoded voxels, ``(value, count)`` byte pairs (value 0 or 1, count 1..255),
in the order x slowest, then z, then y fastest (flat index ``x * d * d + z * d + y``).
Voxel ``(i, j, k)`` has its minimum corner at ``translate + (i, j, k) * scale / d``, in the
file's own units (:func:`vpp.world.io.resample` converts them to metres).

>>> import os, tempfile
>>> from vpp.world.grid import GridGeometry, LabelGrid
>>> path = os.path.join(tempfile.mkdtemp(), "demo.binvox")
>>> grid = LabelGrid.empty(GridGeometry((0.0, 0.0, 0.0), 0.01, (3, 3, 3)))
>>> grid.labels[0, 1, 2] = int(Label.ROI)
>>> write_binvox(path, grid)
>>> read_binvox(path, label=Label.ROI).cells_with(Label.ROI).tolist()
[[0, 1, 2]]
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np
import torch

from vpp.world.grid import GridGeometry, LabelGrid
from vpp.world.io.errors import FileFormatError, atomic_write, header_lines, read_bytes
from vpp.world.labels import Label

__all__ = ["read_binvox", "write_binvox"]

MAGIC = b"#binvox 1"
DEFAULT_MAX_CELLS = 1 << 30  # dim 1024: far beyond any binvox in practice
_KEYS = ("dim", "translate", "scale")


def read_binvox(
    path: str | os.PathLike[str], label: Label = Label.OCCUPIED, max_cells: int = DEFAULT_MAX_CELLS
) -> LabelGrid:
    """Read a binvox file: filled voxels get ``label``, the others ``FREE``.

    The grid keeps the file's units: origin ``translate``, resolution ``scale / dim``.

    Raises:
        FileFormatError: malformed header, non-cubic ``dim``, bad or overflowing run-length
            data, trailing bytes (the message names the file).
        FileNotFoundError: no file at ``path``.

    >>> fruits = read_binvox("VG07_6_fruits.binvox", label=Label.ROI)  # doctest: +SKIP
    """
    data = read_bytes(path)
    dim, translate, scale, start = _read_header(path, data)
    cells = dim**3
    if cells > max_cells:
        raise FileFormatError(path, f"dim {dim} means {cells:,} voxels, over max_cells={max_cells:,}")
    runs = np.frombuffer(data, dtype=np.uint8, offset=start)
    if len(runs) % 2:
        raise FileFormatError(path, f"run-length data has an odd number of bytes ({len(runs)}): truncated")
    values, counts = runs[0::2], runs[1::2].astype(np.int64)
    bad = np.flatnonzero(values > 1)
    if len(bad):
        raise FileFormatError(path, f"run {bad[0]} has value {values[bad[0]]} (expected 0 or 1)")
    ends = np.cumsum(counts)
    covered = int(ends[-1]) if len(ends) else 0
    if covered < cells:
        raise FileFormatError(path, f"run-length data covers {covered:,} of {cells:,} voxels: truncated")
    if covered > cells:
        # Runs past the end: either a count overflows the grid or bytes follow the last voxel.
        last = int(np.searchsorted(ends, cells))
        if ends[last] > cells:
            raise FileFormatError(path, f"run {last} overflows the {dim}^3 grid (count overflow)")
        raise FileFormatError(path, f"{2 * (len(values) - last - 1)} bytes of trailing garbage after the voxels")

    filled = np.repeat(values.astype(bool), counts)
    # File order is [x][z][y]; the grid's is [x][y][z].
    labels = np.where(filled.reshape(dim, dim, dim).transpose(0, 2, 1), np.uint8(int(label)), np.uint8(Label.FREE))
    geometry = GridGeometry(origin=translate, resolution=scale / dim, shape=(dim, dim, dim))
    return LabelGrid(torch.from_numpy(np.ascontiguousarray(labels)), geometry)


def write_binvox(
    path: str | os.PathLike[str], grid: LabelGrid, labels: Sequence[Label] = (Label.OCCUPIED, Label.ROI)
) -> None:
    """Write the cells of ``grid`` whose label is in ``labels`` as a binvox file, atomically.

    binvox grids are cubes: a non-cubic grid is padded with empty voxels at its high end to
    ``d = max(shape)``, with ``translate = origin`` and ``scale = d * resolution``.

    >>> write_binvox("fruits.binvox", grid, labels=(Label.ROI,))  # doctest: +SKIP
    """
    shape = grid.geometry.shape
    dim = max(shape)
    filled = np.isin(grid.labels.cpu().numpy(), [int(v) for v in labels])
    cube = np.zeros((dim, dim, dim), dtype=np.uint8)
    cube[: shape[0], : shape[1], : shape[2]] = filled
    flat = cube.transpose(0, 2, 1).ravel()  # file order [x][z][y]
    # Runs of equal values, then each split into pieces of at most 255 (one count byte).
    starts = np.flatnonzero(np.concatenate(([True], flat[1:] != flat[:-1])))
    lengths = np.diff(np.append(starts, len(flat)))
    pieces = (lengths - 1) // 255 + 1
    counts = np.full(int(pieces.sum()), 255, dtype=np.int64)
    last = np.cumsum(pieces) - 1
    counts[last] = lengths - 255 * (pieces - 1)
    pairs = np.stack((np.repeat(flat[starts], pieces), counts), axis=1).astype(np.uint8)

    tx, ty, tz = grid.geometry.origin
    scale = dim * grid.geometry.resolution
    header = f"#binvox 1\ndim {dim} {dim} {dim}\ntranslate {tx!r} {ty!r} {tz!r}\nscale {scale!r}\ndata\n"
    atomic_write(path, lambda f: (f.write(header.encode()), f.write(pairs.tobytes())))


def _read_header(path: str | os.PathLike[str], data: bytes) -> tuple[int, tuple[float, float, float], float, int]:
    """``(dim, translate, scale, offset of the voxel data)``."""
    first_end = data.find(b"\n")
    if data[: first_end if first_end >= 0 else len(data)].rstrip(b"\r ") != MAGIC:
        shown = data[: first_end if 0 <= first_end < 80 else 80]
        raise FileFormatError(path, f"not a binvox v1 file: first line {shown!r}, expected {MAGIC!r}")
    pos = first_end + 1
    fields: dict[str, list[str]] = {}
    for line, after in header_lines(path, data, pos):
        key, *values = line.split()
        if key == "data":
            pos = after
            break
        if key not in _KEYS:
            raise FileFormatError(path, f"unknown header line {line[:80]!r}")
        fields[key] = values
    for key in _KEYS:
        if key not in fields:
            raise FileFormatError(path, f"header lacks the '{key}' line")
    try:
        dims = [int(v) for v in fields["dim"]]
        translate = tuple(float(v) for v in fields["translate"])
        (scale,) = (float(v) for v in fields["scale"])
    except ValueError:
        raise FileFormatError(path, f"bad header values {fields!r}") from None
    if len(dims) != 3 or len(set(dims)) != 1 or dims[0] < 1:
        raise FileFormatError(path, f"wrong dim {' '.join(fields['dim'])!r}: expected three equal positive sizes")
    if len(translate) != 3 or not all(math.isfinite(v) for v in translate):
        raise FileFormatError(path, f"translate must be 3 finite numbers, got {' '.join(fields['translate'])!r}")
    if not (math.isfinite(scale) and scale > 0):
        raise FileFormatError(path, f"scale must be positive, got {scale!r}")
    return dims[0], translate, scale, pos  # type: ignore[return-value]
