"""Regular voxel grids: geometry (where the cells are) and labelled grids (what they hold).

Conventions (see ``docs/concepts``): world frame z up, metres everywhere at the public
interface; a grid of ``shape = (nx, ny, nz)`` cells of edge ``resolution`` metres whose
cell ``(0, 0, 0)`` has its minimum corner at ``origin``. Cell ``(i, j, k)`` spans
``origin + [i, i+1) * resolution`` along x, and so on. Arrays are indexed ``[i, j, k]``
(x, y, z), C order, so the flat index is ``(i * ny + j) * nz + k``.

>>> g = GridGeometry(origin=(0.0, 0.0, 0.0), resolution=0.01, shape=(400, 400, 150))
>>> g.world_to_cell(torch.tensor([[0.005, 1.0, 1.499]])).tolist()
[[0, 100, 149]]
>>> g.cell_to_world(torch.tensor([[0, 0, 0]])).tolist()
[[0.005, 0.005, 0.005]]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from vpp.world.labels import Label


@dataclass(frozen=True)
class GridGeometry:
    """Placement of a regular grid in the world.

    Args:
        origin: world coordinates (metres) of the minimum corner of cell ``(0, 0, 0)``.
        resolution: cell edge length in metres, > 0.
        shape: number of cells along x, y, z, each >= 1.
    """

    origin: tuple[float, float, float]
    resolution: float
    shape: tuple[int, int, int]

    def __post_init__(self) -> None:
        origin = tuple(float(v) for v in self.origin)
        shape = tuple(int(v) for v in self.shape)
        if len(origin) != 3 or not all(math.isfinite(v) for v in origin):
            raise ValueError(f"grid origin must be 3 finite numbers, got {self.origin!r}")
        if len(shape) != 3 or any(v < 1 for v in shape):
            raise ValueError(f"grid shape must be 3 positive integers, got {self.shape!r}")
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"grid resolution must be a positive number of metres, got {self.resolution!r}")
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "resolution", float(self.resolution))

    @classmethod
    def from_bounds(cls, lower: Sequence[float], upper: Sequence[float], resolution: float) -> GridGeometry:
        """The grid of ``resolution`` cells that covers the box ``[lower, upper]``.

        >>> GridGeometry.from_bounds((0, 0, 0), (4, 4, 1.5), 0.01).shape
        (400, 400, 150)
        """
        if not (math.isfinite(resolution) and resolution > 0):
            raise ValueError(f"grid resolution must be a positive number of metres, got {resolution!r}")
        if len(lower) != 3 or len(upper) != 3 or any(u <= lo for lo, u in zip(lower, upper, strict=True)):
            raise ValueError(f"grid bounds must satisfy lower < upper on every axis, got {lower!r}, {upper!r}")
        # round() first so that 4.0 / 0.01 gives 400 cells, not 401 from 400.00000000000006.
        shape = tuple(max(1, math.ceil(round((u - lo) / resolution, 6))) for lo, u in zip(lower, upper, strict=True))
        return cls(origin=tuple(float(v) for v in lower), resolution=resolution, shape=shape)  # type: ignore[arg-type]

    @property
    def num_cells(self) -> int:
        """Total number of cells."""
        nx, ny, nz = self.shape
        return nx * ny * nz

    @property
    def upper(self) -> tuple[float, float, float]:
        """World coordinates of the grid's maximum corner."""
        return tuple(o + n * self.resolution for o, n in zip(self.origin, self.shape, strict=True))  # type: ignore[return-value]

    @property
    def size(self) -> tuple[float, float, float]:
        """Extent of the grid in metres along x, y, z."""
        return tuple(n * self.resolution for n in self.shape)  # type: ignore[return-value]

    def _origin_tensor(self, like: torch.Tensor) -> torch.Tensor:
        dtype = like.dtype if like.is_floating_point() else torch.float64
        return torch.tensor(self.origin, dtype=dtype, device=like.device)

    def world_to_cell(self, points: torch.Tensor) -> torch.Tensor:
        """Integer cell indices ``(..., 3)`` of world points ``(..., 3)`` (not bounds-checked)."""
        return torch.floor((points - self._origin_tensor(points)) / self.resolution).long()

    def cell_to_world(self, cells: torch.Tensor) -> torch.Tensor:
        """World coordinates ``(..., 3)`` of the centres of cells ``(..., 3)``, float64."""
        cells = cells.to(torch.float64)
        return self._origin_tensor(cells) + (cells + 0.5) * self.resolution

    def contains_cell(self, cells: torch.Tensor) -> torch.Tensor:
        """Boolean ``(...)``: whether each cell index ``(..., 3)`` lies inside the grid."""
        shape = torch.tensor(self.shape, device=cells.device)
        return ((cells >= 0) & (cells < shape)).all(dim=-1)

    def contains_point(self, points: torch.Tensor) -> torch.Tensor:
        """Boolean ``(...)``: whether each world point ``(..., 3)`` lies inside the grid."""
        return self.contains_cell(self.world_to_cell(points))

    def flat_index(self, cells: torch.Tensor) -> torch.Tensor:
        """C-order flat indices ``(...)`` of cells ``(..., 3)``."""
        _, ny, nz = self.shape
        return (cells[..., 0] * ny + cells[..., 1]) * nz + cells[..., 2]

    def unflat_index(self, flat: torch.Tensor) -> torch.Tensor:
        """Cells ``(..., 3)`` of C-order flat indices ``(...)``."""
        _, ny, nz = self.shape
        return torch.stack((flat // (ny * nz), (flat // nz) % ny, flat % nz), dim=-1)


@dataclass
class LabelGrid:
    """A labelled voxel grid: ``labels`` (uint8, ``geometry.shape``) of :class:`Label` codes.

    What the readers in :mod:`vpp.world.io` return and what scenes are made of.

    >>> g = LabelGrid.empty(GridGeometry((0, 0, 0), 0.1, (2, 2, 2)))
    >>> g.count(Label.FREE)
    8
    """

    labels: torch.Tensor
    geometry: GridGeometry

    def __post_init__(self) -> None:
        if tuple(self.labels.shape) != self.geometry.shape:
            raise ValueError(
                f"labels of shape {tuple(self.labels.shape)} do not match grid shape {self.geometry.shape}"
            )
        if self.labels.dtype != torch.uint8:
            raise ValueError(f"labels must be uint8 Label codes, got dtype {self.labels.dtype}")

    @classmethod
    def empty(cls, geometry: GridGeometry, fill: Label = Label.FREE, device: torch.device | str = "cpu") -> LabelGrid:
        """A grid of ``geometry`` with every cell ``fill`` (free by default: empty space)."""
        return cls(torch.full(geometry.shape, int(fill), dtype=torch.uint8, device=device), geometry)

    def count(self, label: Label) -> int:
        """Number of cells with ``label``."""
        return int((self.labels == int(label)).sum())

    def cells_with(self, label: Label) -> torch.Tensor:
        """Indices ``(N, 3)`` of the cells with ``label``."""
        return torch.nonzero(self.labels == int(label))

    def to(self, device: torch.device | str) -> LabelGrid:
        """The same grid on ``device``."""
        return LabelGrid(self.labels.to(device), self.geometry)
