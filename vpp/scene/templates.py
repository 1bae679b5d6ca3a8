"""Plant templates: one plant as a small labelled grid in its own frame, with its fruits.

A :class:`PlantTemplate` is what scenes are stamped from. Its frame: the plant's base
centre at ``x = y = 0`` (to the nearest cell), the ground at ``z = 0``, z up, metres.
Cells are ``OCCUPIED`` (stem, branches, leaves), ``ROI`` (fruit) or ``FREE``; the grid
is the tight bounding box of the plant, so the grid's extent *is* the plant's box.
Its origin is a multiple of the resolution, so templates stamp into any world grid of
the same resolution cell for cell.

Each fruit owns its cells through ``fruit_index`` (0: no fruit, ``k``: ``fruits[k - 1]``);
flips, swaps and yaw rotations transform it with the labels, so a placed plant's fruit
list is recomputed from its own cells and always agrees with the ROI cells. The fruit
records and how fruit cells are found live in :mod:`vpp.scene.fruit_labels`.

Loaded plants come from :mod:`vpp.scene.loaders` (binvox, mesh or OctoMap files);
procedural ones from :mod:`vpp.scene.plants`.

>>> import torch
>>> from vpp.world import GridGeometry, Label
>>> labels = torch.full((3, 3, 4), int(Label.FREE), dtype=torch.uint8)
>>> labels[1, 1, :] = int(Label.OCCUPIED)          # a stem
>>> labels[2, 1:3, 2:4] = int(Label.ROI)            # one fruit
>>> t = PlantTemplate.from_labels("toy", labels, resolution=0.1)
>>> t.num_fruits, t.fruits[0].num_cells, t.height
(1, 4, 0.4)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

# Fruit is defined beside the labelling that makes its records (one dependency direction:
# templates use the labelling, not the reverse); it stays importable from here.
from vpp.scene.fruit_labels import Fruit, label_fruits, renumber_fruits
from vpp.world.grid import GridGeometry, LabelGrid
from vpp.world.labels import Label

__all__ = ["PlantTemplate", "SourceFrame"]

# Sub-samples per cell edge (x and y) when a yaw rotation re-quantizes a template: 2 x 2
# points per cell keep a voxelized surface closed after any rotation (tested on closed shells).
_YAW_SUPERSAMPLE = 2


@dataclass(frozen=True)
class SourceFrame:
    """How a loaded template's frame relates to its files: ``p_template = scale * p_file + offset``.

    ``p_file`` is in the plant file's units; a point of the fruit file is first multiplied by
    ``fruit_scale`` (fruit file units to plant file units).

    >>> SourceFrame(2.0, (1.0, 0.0, 0.0)).plant_to_template([(0.5, 0.5, 0.5)])
    [(2.0, 1.0, 1.0)]
    """

    scale: float
    offset: tuple[float, float, float]
    fruit_scale: float = 1.0

    def plant_to_template(self, points: Sequence[Sequence[float]]) -> list[tuple[float, float, float]]:
        """Points of the plant file's frame, in template metres."""
        return [tuple(self.scale * v + o for v, o in zip(p, self.offset, strict=True)) for p in points]  # type: ignore[misc]

    def fruit_to_template(self, points: Sequence[Sequence[float]]) -> list[tuple[float, float, float]]:
        """Points of the fruit file's frame (e.g. its fruit boxes), in template metres."""
        return self.plant_to_template([[v * self.fruit_scale for v in p] for p in points])


@dataclass(frozen=True, eq=False)  # tensors have no single truth value: compare by identity
class PlantTemplate:
    """A plant in its own frame: a tight labelled grid plus its fruits (see the module docs).

    Treat templates as immutable: scenes share cached templates, and every transform
    (:meth:`flipped`, :meth:`swapped`, :meth:`yawed`) returns a new one.

    Attributes:
        name: what the plant is (a preset name with its seed, or a file stem).
        grid: the labels; ``grid.geometry.origin`` is a multiple of the resolution, z from 0.
        fruit_index: int16 tensor of the grid's shape; 0 outside fruits, ``k`` in ``fruits[k-1]``.
        fruits: the fruits, in template metres.
        source_frame: for a loaded plant, how its files map into this frame (transforms drop it).
    """

    name: str
    grid: LabelGrid
    fruit_index: torch.Tensor
    fruits: tuple[Fruit, ...] = field(default=())
    source_frame: SourceFrame | None = None

    def __post_init__(self) -> None:
        if tuple(self.fruit_index.shape) != self.grid.geometry.shape:
            raise ValueError(
                f"template {self.name!r}: fruit_index shape {tuple(self.fruit_index.shape)} "
                f"does not match grid shape {self.grid.geometry.shape}"
            )
        object.__setattr__(self, "fruits", tuple(self.fruits))

    # -- construction -------------------------------------------------------------------

    @classmethod
    def from_labels(
        cls,
        name: str,
        labels: torch.Tensor,
        resolution: float,
        fruit_index: torch.Tensor | None = None,
        origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
        centre: bool = True,
    ) -> PlantTemplate:
        """A template from a label array: trimmed to the plant, recentred, fruits found.

        Args:
            name: the template's name.
            labels: uint8 :class:`Label` codes ``(nx, ny, nz)``, z up; any grid placement.
            resolution: cell edge in metres.
            fruit_index: which fruit each ROI cell belongs to (0 elsewhere); by default the
                ROI cells' connected components, touching fruits split (:func:`label_fruits`).
            origin: where the minimum corner of ``labels[0, 0, 0]`` lies, in metres; a
                multiple of ``resolution``. Used only when ``centre`` is false.
            centre: put the base centre (the x/y centre of the plant's box) at ``x = y = 0``,
                to the nearest cell, and the lowest plant cell at ``z = 0``.
        """
        labels = labels.to(torch.uint8).cpu()
        solid = labels != int(Label.FREE)
        if not solid.numpy().any():
            raise ValueError(f"template {name!r}: the grid holds no plant cell (all free)")
        if fruit_index is None:
            fruit_index = torch.from_numpy(label_fruits((labels == int(Label.ROI)).numpy()))
        # Trim to the plant's box so the grid extent is the collision box.
        # (numpy: torch's multi-axis any() is ~50x slower on CPU)
        hits = [np.flatnonzero(solid.numpy().any(axis=tuple(d for d in range(3) if d != a))) for a in range(3)]
        lower = [int(h[0]) for h in hits]
        upper = [int(h[-1]) + 1 for h in hits]
        window = tuple(slice(lo, hi) for lo, hi in zip(lower, upper, strict=True))
        labels = labels[window].contiguous()
        fruit_index = fruit_index[window].to(torch.int16).contiguous()
        nx, ny, _ = labels.shape
        # Centring on whole cells keeps the origin on the resolution's lattice.
        if centre:
            origin = (-(nx // 2) * resolution, -(ny // 2) * resolution, 0.0)
        else:
            origin = tuple(o + lo * resolution for o, lo in zip(origin, lower, strict=True))  # type: ignore[assignment]
        grid = LabelGrid(labels, GridGeometry(origin, resolution, tuple(labels.shape)))  # type: ignore[arg-type]
        fruit_index, fruits = renumber_fruits(fruit_index, grid.geometry)
        return cls(name=name, grid=grid, fruit_index=fruit_index, fruits=fruits)

    # -- what it is ---------------------------------------------------------------------

    @property
    def resolution(self) -> float:
        """Cell edge in metres."""
        return self.grid.geometry.resolution

    @property
    def shape(self) -> tuple[int, int, int]:
        """Cells along x, y, z."""
        return self.grid.geometry.shape

    @property
    def box_min(self) -> tuple[float, float, float]:
        """Minimum corner of the plant's box, template metres."""
        return self.grid.geometry.origin

    @property
    def box_max(self) -> tuple[float, float, float]:
        """Maximum corner of the plant's box, template metres."""
        return self.grid.geometry.upper

    @property
    def size(self) -> tuple[float, float, float]:
        """Extent of the plant's box in metres (x, y, z)."""
        return self.grid.geometry.size

    @property
    def height(self) -> float:
        """Height of the plant in metres (top of its highest cell)."""
        return self.grid.geometry.upper[2]

    @property
    def num_fruits(self) -> int:
        """Number of fruits."""
        return len(self.fruits)

    def count(self, label: Label) -> int:
        """Number of cells with ``label``."""
        return self.grid.count(label)

    # -- transforms (all exact except yaw) ----------------------------------------------

    def flipped(self, x: bool = False, y: bool = False) -> PlantTemplate:
        """The plant mirrored about the plane ``x = 0`` and/or ``y = 0`` of its frame."""
        dims = [a for a, f in ((0, x), (1, y)) if f]
        if not dims:
            return self
        g = self.grid.geometry
        origin = list(g.origin)
        for a in dims:
            origin[a] = -g.upper[a]

        def mirror(f: Fruit) -> Fruit:
            centre, lo, hi = list(f.centre), list(f.box_min), list(f.box_max)
            for a in dims:
                centre[a], lo[a], hi[a] = -centre[a], -f.box_max[a], -f.box_min[a]
            return Fruit(tuple(centre), tuple(lo), tuple(hi), f.num_cells, f.plant)  # type: ignore[arg-type]

        labels, index = self.grid.labels.flip(dims), self.fruit_index.flip(dims)
        return self._moved(labels, index, tuple(origin), [mirror(f) for f in self.fruits])

    def swapped(self) -> PlantTemplate:
        """The plant with its x and y axes exchanged (a mirror about the plane ``x = y``)."""
        g = self.grid.geometry

        def swap(v: tuple[float, float, float]) -> tuple[float, float, float]:
            return (v[1], v[0], v[2])

        fruits = [Fruit(swap(f.centre), swap(f.box_min), swap(f.box_max), f.num_cells, f.plant) for f in self.fruits]
        labels, index = self.grid.labels.permute(1, 0, 2), self.fruit_index.permute(1, 0, 2)
        return self._moved(labels, index, swap(g.origin), fruits)

    def yawed(self, angle: float) -> PlantTemplate:
        """The plant rotated by ``angle`` radians about the z axis through its base centre.

        Cells are re-quantized: each non-free cell is sampled at 2 x 2 points in x/y, the
        points are rotated and binned into the new grid, and a cell takes the highest label
        of the points it receives (ROI over OCCUPIED). Dense sampling keeps one-cell-thick
        leaves closed; the price is a slight thickening (more occupied cells than before).

        >>> import torch
        >>> labels = torch.full((5, 1, 1), 2, dtype=torch.uint8)
        >>> PlantTemplate.from_labels("bar", labels, 0.1).yawed(math.pi / 2).shape
        (1, 5, 1)
        """
        quarter = angle / (math.pi / 2)
        if abs(quarter - round(quarter)) < 1e-9:
            return self._quarter_turns(round(quarter) % 4)
        g = self.grid.geometry
        res = g.resolution
        # numpy: fancy-index assignment beats torch's scatter_reduce several times on CPU.
        src = self.grid.labels.numpy()
        cells = np.argwhere(src != int(Label.FREE))
        codes = src[cells[:, 0], cells[:, 1], cells[:, 2]]
        ids = self.fruit_index.numpy()[cells[:, 0], cells[:, 1], cells[:, 2]]
        s = _YAW_SUPERSAMPLE
        offsets = (np.arange(s) + 0.5) / s
        sub = np.stack(np.meshgrid(offsets, offsets, indexing="ij"), axis=-1).reshape(-1, 2)
        # Global lattice coordinates (cells) of the sub-points: the origin is a multiple of res.
        base = np.asarray(g.origin[:2]) / res
        xy = (cells[:, None, :2] + sub[None] + base).reshape(-1, 2)
        c, sn = math.cos(angle), math.sin(angle)
        q = np.floor(xy @ np.array([[c, sn], [-sn, c]])).astype(np.int64)
        lo = q.min(axis=0)
        q -= lo
        shape = (int(q[:, 0].max()) + 1, int(q[:, 1].max()) + 1, g.shape[2])
        flat = (q[:, 0] * shape[1] + q[:, 1]) * shape[2] + np.repeat(cells[:, 2], len(sub))
        codes = np.repeat(codes, len(sub))
        ids = np.repeat(ids, len(sub))
        labels = np.full(shape[0] * shape[1] * shape[2], int(Label.FREE), dtype=np.uint8)
        index = np.zeros(labels.shape, dtype=np.int16)
        # A cell takes the highest label its points bring: write OCCUPIED first, ROI over it.
        occupied = codes == int(Label.OCCUPIED)
        labels[flat[occupied]] = int(Label.OCCUPIED)
        roi = codes == int(Label.ROI)
        labels[flat[roi]] = int(Label.ROI)
        index[flat[roi]] = ids[roi]
        origin = (float(lo[0]) * res, float(lo[1]) * res, g.origin[2])
        return self._rebuilt(torch.from_numpy(labels.reshape(shape)), torch.from_numpy(index.reshape(shape)), origin)

    def _quarter_turns(self, k: int) -> PlantTemplate:
        """Exact rotation by ``k * 90`` degrees (no re-sampling needed)."""
        if k == 0:
            return self
        if k == 2:
            return self.flipped(x=True, y=True)
        # +90 deg: (x, y) -> (-y, x) = swap then flip x; -90 deg: swap then flip y.
        return self.swapped().flipped(x=(k == 1), y=(k == 3))

    def _moved(
        self, labels: torch.Tensor, index: torch.Tensor, origin: tuple[float, ...], fruits: list[Fruit]
    ) -> PlantTemplate:
        """A cell-exact rearrangement (flip, swap) whose fruit records were transformed alongside."""
        geometry = GridGeometry(tuple(origin), self.resolution, tuple(labels.shape))  # type: ignore[arg-type]
        grid = LabelGrid(labels.contiguous(), geometry)
        return PlantTemplate(name=self.name, grid=grid, fruit_index=index.contiguous(), fruits=tuple(fruits))

    def _rebuilt(self, labels: torch.Tensor, index: torch.Tensor, origin: tuple[float, ...]) -> PlantTemplate:
        geometry = GridGeometry(tuple(origin), self.resolution, tuple(labels.shape))  # type: ignore[arg-type]
        grid = LabelGrid(labels.contiguous(), geometry)
        index, fruits = renumber_fruits(index.contiguous(), geometry)
        return PlantTemplate(name=self.name, grid=grid, fruit_index=index, fruits=fruits)
