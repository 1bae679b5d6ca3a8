"""Plant templates: one plant as a small labelled grid in its own frame, with its fruits.

A :class:`PlantTemplate` is what scenes are stamped from. Its frame: the plant's base
centre at ``x = y = 0`` (to the nearest cell), the ground at ``z = 0``, z up, metres.
Cells are ``OCCUPIED`` (stem, branches, leaves), ``ROI`` (fruit) or ``FREE``; the grid
is the tight bounding box of the plant, so the grid's extent *is* the plant's box.
Its origin is a multiple of the resolution, so templates stamp into any world grid of
the same resolution cell for cell.

Each fruit owns its cells through ``fruit_index`` (0: no fruit, ``k``: ``fruits[k - 1]``);
flips, swaps and yaw rotations transform it with the labels, so a placed plant's fruit
list is recomputed from its own cells and always agrees with the ROI cells.

Loaded plants (:func:`load_plant`) come from binvox or mesh files; procedural ones from
:mod:`vpp.scene.plants`.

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

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import trimesh
import yaml
from scipy import ndimage

from vpp.world.grid import GridGeometry, LabelGrid
from vpp.world.io import FileFormatError, crop, load_mesh, read_binvox, resample
from vpp.world.labels import Label

__all__ = [
    "VG07_6_FRUIT_SCALE",
    "Fruit",
    "PlantTemplate",
    "SourceFrame",
    "fruit_stats",
    "label_fruits",
    "load_plant",
    "load_vg07_6",
    "plant_from_grids",
    "read_fruit_boxes",
]

# 26-connectivity: fruit voxels that only touch at an edge or a corner still form one fruit.
_CONNECT_26 = np.ones((3, 3, 3), dtype=bool)
# Sub-samples per cell edge (x and y) when a yaw rotation re-quantizes a template: 2 x 2
# points per cell keep a voxelized surface closed after any rotation (tested on closed shells).
_YAW_SUPERSAMPLE = 2


@dataclass(frozen=True)
class Fruit:
    """One fruit: where it is and how big, in metres of the frame it belongs to.

    Attributes:
        centre: mean of the fruit's cell centres.
        box_min, box_max: axis-aligned box of its cells (outer cell faces).
        num_cells: number of ROI cells.
        plant: index of the plant in its scene (``None`` in a template).

    >>> f = Fruit((0.0, 0.0, 0.3), (-0.03, -0.03, 0.26), (0.03, 0.03, 0.34), 120)
    >>> [round(v, 2) for v in f.size]
    [0.06, 0.06, 0.08]
    """

    centre: tuple[float, float, float]
    box_min: tuple[float, float, float]
    box_max: tuple[float, float, float]
    num_cells: int
    plant: int | None = None

    @property
    def size(self) -> tuple[float, float, float]:
        """Edge lengths of the fruit's box in metres."""
        return tuple(hi - lo for lo, hi in zip(self.box_min, self.box_max, strict=True))  # type: ignore[return-value]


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
        fruit_index, fruits = _renumber(fruit_index, grid.geometry)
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
        index, fruits = _renumber(index.contiguous(), geometry)
        return PlantTemplate(name=self.name, grid=grid, fruit_index=index, fruits=fruits)


def fruit_stats(fruit_index: torch.Tensor, geometry: GridGeometry, count: int | None = None) -> list[Fruit]:
    """The :class:`Fruit` records of the ids ``1..count`` in ``fruit_index``, in ``geometry``'s frame.

    Ids with no cell are skipped. Vectorized: one pass over the fruit cells.

    >>> index = torch.zeros(4, 1, 1, dtype=torch.int16); index[1:3] = 1
    >>> fruit_stats(index, GridGeometry((0, 0, 0), 0.5, (4, 1, 1)))[0].box_max
    (1.5, 0.5, 0.5)
    """
    # numpy: these small reductions are several times faster than torch's on CPU.
    index = fruit_index.cpu().numpy()
    cells = np.argwhere(index > 0)
    if len(cells) == 0:
        return []
    ids = index[cells[:, 0], cells[:, 1], cells[:, 2]].astype(np.int64) - 1
    n = int(ids.max()) + 1 if count is None else count
    counts = np.bincount(ids, minlength=n)
    lo = np.full((n, 3), np.iinfo(np.int64).max, dtype=np.int64)
    hi = np.full((n, 3), -1, dtype=np.int64)
    np.minimum.at(lo, ids, cells)
    np.maximum.at(hi, ids, cells)
    total = np.stack([np.bincount(ids, weights=cells[:, a], minlength=n) for a in range(3)], axis=1)
    origin = np.asarray(geometry.origin, dtype=np.float64)
    res = geometry.resolution
    fruits = []
    for k in np.flatnonzero(counts):
        fruits.append(
            Fruit(
                centre=_tuple3(origin + (total[k] / counts[k] + 0.5) * res),
                box_min=_tuple3(origin + lo[k] * res),
                box_max=_tuple3(origin + (hi[k] + 1) * res),
                num_cells=int(counts[k]),
            )
        )
    return fruits


def label_fruits(roi: np.ndarray, split_touching: bool = True, max_erosion: int = 3) -> np.ndarray:
    """Fruit ids (int16, 0 = none) for a boolean ROI mask: one id per fruit.

    Fruits are the 26-connected components of the ROI cells. Two fruits that touch make
    one component; with ``split_touching`` a component is split where eroding its solid
    (holes filled, so hollow shells work too) by up to ``max_erosion`` cells leaves
    several substantial cores, each cell going to its nearest core. A single convex fruit
    erodes to one core and is never split.

    >>> i, j, k = np.indices((16, 9, 9))
    >>> ball = lambda c: (i - c) ** 2 + (j - 4) ** 2 + (k - 4) ** 2 <= 12
    >>> roi = ball(4) | ball(11)   # two balls touching: one component
    >>> int(label_fruits(roi, split_touching=False).max()), int(label_fruits(roi).max())
    (1, 2)
    """
    components, _ = ndimage.label(roi, structure=_CONNECT_26)
    out = np.zeros(roi.shape, dtype=np.int16)
    next_id = 1
    for k, window in enumerate(ndimage.find_objects(components), start=1):
        mask = components[window] == k
        parts = _split_touching(mask, max_erosion) if split_touching else mask.astype(np.int32)
        for p in range(1, int(parts.max()) + 1):
            out[window][parts == p] = next_id
            next_id += 1
    return out


def _split_touching(mask: np.ndarray, max_erosion: int) -> np.ndarray:
    """``mask`` as parts 1..m: split where erosion leaves several big cores, else one part."""
    padded = np.pad(mask, 1)
    solid = ndimage.binary_fill_holes(padded)
    for depth in range(1, max_erosion + 1):
        core = ndimage.binary_erosion(solid, structure=ndimage.generate_binary_structure(3, 1), iterations=depth)
        cores, m = ndimage.label(core, structure=_CONNECT_26)
        if m == 0:
            break
        sizes = np.bincount(cores.ravel())[1:]
        # A real fruit's core holds a good share of the blob; bumps and stalks erode to crumbs.
        big = np.flatnonzero(sizes >= max(4, 0.1 * sizes.max())) + 1
        if len(big) >= 2:
            keep = np.isin(cores, big)
            relabelled = np.zeros_like(cores)
            for new, old in enumerate(big, start=1):
                relabelled[cores == old] = new
            # Each cell of the original mask joins its nearest core.
            _, nearest = ndimage.distance_transform_edt(~keep, return_indices=True)
            assigned = relabelled[tuple(nearest)]
            return np.where(padded, assigned, 0)[1:-1, 1:-1, 1:-1]
    return mask.astype(np.int32)


def _renumber(index: torch.Tensor, geometry: GridGeometry) -> tuple[torch.Tensor, tuple[Fruit, ...]]:
    """Fruit ids made consecutive (ids whose cells all vanished are dropped), with their stats."""
    flat = index.cpu().numpy().astype(np.int64, copy=False)
    present = np.flatnonzero(np.bincount(flat.ravel())[1:]) + 1
    if len(present) and int(present[-1]) != len(present):
        lookup = np.zeros(int(present[-1]) + 1, dtype=np.int16)
        lookup[present] = np.arange(1, len(present) + 1, dtype=np.int16)
        index = torch.from_numpy(lookup[flat])
    index = index.to(torch.int16)
    return index, tuple(fruit_stats(index, geometry, len(present)))


def _tuple3(values: np.ndarray) -> tuple[float, float, float]:
    return (float(values[0]), float(values[1]), float(values[2]))


# -- loaded plants ----------------------------------------------------------------------

#: VG07_6: its plant binvox is in inches, its fruit binvox and fruit boxes (yaml) in metres,
#: both about the same origin (the plant model's): fruit units -> plant units is 1 / 0.0254.
VG07_6_FRUIT_SCALE = 1.0 / 0.0254


def load_plant(
    plant_path: str | os.PathLike[str],
    fruit_path: str | os.PathLike[str] | None = None,
    target_height: float | None = None,
    scale: float | None = None,
    resolution: float = 0.01,
    *,
    fruit_scale: float = 1.0,
    part_labels: Mapping[str, Label] | None = None,
    fill: bool = False,
    samples: int | None = 2,
    fruit_samples: int | None = 1,
    name: str | None = None,
) -> PlantTemplate:
    """A template from a plant file (binvox or any mesh) and, optionally, a fruit file.

    The plant is scaled (to ``target_height`` metres, or by ``scale`` from its file units to
    metres, or kept as metres), recentred (box centre at ``x = y = 0`` to the nearest cell,
    lowest cell at ``z = 0``) and resampled to ``resolution``; the fruit file's cells become
    ``ROI`` (over the plant's), as do mesh parts that ``part_labels`` maps to ``Label.ROI``.
    Fruits are the ROI components, touching ones split (:func:`label_fruits`).

    Args:
        plant_path: ``.binvox`` (read with :func:`~vpp.world.io.read_binvox`) or a mesh
            (read with :func:`~vpp.world.io.load_mesh`).
        fruit_path: a second file holding only the fruits, in the plant's frame.
        target_height: plant height in metres; excludes ``scale``.
        scale: factor from the plant file's units to metres.
        resolution: cell edge in metres.
        fruit_scale: factor from the fruit file's units to the plant file's (1: same units).
        part_labels: mesh part name patterns to labels, e.g. ``{"fruit": Label.ROI}``.
        fill: fill closed mesh parts of the plant file (binvox files are taken as they are;
            fruit meshes are always filled).
        samples: how the plant's binvox voxels are resampled (see
            :func:`~vpp.world.io.resample`): 2 points per voxel edge for the fine plant voxels
            (reproduces the reference's VG07_6 grid).
        fruit_samples: how the fruits' binvox voxels are resampled: nearest neighbour (1)
            for fruit shells close to the target resolution (keeps them one cell thick).
        name: the template's name (default: the plant file's stem).

    When the files are binvox, the plant's lowest corner is moved onto a cell corner before
    resampling, so its box takes exactly ``ceil(extent / resolution)`` cells per axis.
    The template's ``source_frame`` maps points of the files (e.g. fruit boxes) into it.

    >>> t = load_plant("VG07_6.binvox", "VG07_6_fruits.binvox", target_height=0.85,
    ...                fruit_scale=VG07_6_FRUIT_SCALE)  # doctest: +SKIP
    """
    if target_height is not None and scale is not None:
        raise ValueError(f"load_plant: give target_height or scale, not both (got {target_height!r}, {scale!r})")
    if not (math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"load_plant: resolution must be a positive number of metres, got {resolution!r}")
    if not (math.isfinite(fruit_scale) and fruit_scale > 0):
        raise ValueError(f"load_plant: fruit_scale must be positive, got {fruit_scale!r}")
    raw = _crop_solid(read_binvox(plant_path), plant_path) if _is_binvox(plant_path) else None
    if raw is not None:
        lower = np.asarray(raw.geometry.origin, dtype=np.float64)
        extent = raw.geometry.size[2]
    else:
        bounds = _mesh_bounds(plant_path)
        lower, extent = bounds[0], float(bounds[1][2] - bounds[0][2])
    if target_height is not None:
        if not (math.isfinite(target_height) and target_height > 0):
            raise ValueError(f"load_plant: target_height must be a positive number of metres, got {target_height!r}")
        s = target_height / extent
    else:
        s = 1.0 if scale is None else float(scale)
        if not (math.isfinite(s) and s > 0):
            raise ValueError(f"load_plant: scale must be a positive number, got {scale!r}")

    # Aligning the plant's corner to the lattice needs a sub-cell shift, which only a grid
    # (binvox) source can take; mesh files keep their own placement.
    exact = raw is not None and (fruit_path is None or _is_binvox(fruit_path))
    shift = lower if exact else np.zeros(3)
    if raw is not None:
        grids = [_binvox_in_metres(raw, 1.0, shift, s, resolution, samples)]
    else:
        grids = [load_mesh(plant_path, resolution, label=Label.OCCUPIED, part_labels=part_labels, scale=s, fill=fill)]
    if fruit_path is not None:
        if _is_binvox(fruit_path):
            fruits = _crop_solid(read_binvox(fruit_path, label=Label.ROI), fruit_path)
            grids.append(_binvox_in_metres(fruits, fruit_scale, shift, s, resolution, fruit_samples))
        else:
            grids.append(load_mesh(fruit_path, resolution, label=Label.ROI, scale=s * fruit_scale, fill=True))
    merged = crop(_merge(grids, resolution))
    template = PlantTemplate.from_labels(name or Path(plant_path).stem, merged.labels, resolution)
    # p_template = (p_file - shift) * s + (template origin - merged origin).
    delta = np.asarray(template.box_min) - np.asarray(merged.geometry.origin)
    offset = tuple(float(v) for v in delta - shift * s)
    frame = SourceFrame(scale=s, offset=offset, fruit_scale=fruit_scale)  # type: ignore[arg-type]
    return dataclasses.replace(template, source_frame=frame)


def plant_from_grids(name: str, grids: Sequence[LabelGrid]) -> PlantTemplate:
    """A template from voxel grids on one lattice, such as OctoMap files of a plant and its fruits.

    The grids are merged (a cell takes the highest label any grid gives it, so ``ROI``
    wins over ``OCCUPIED``), ``UNKNOWN`` cells become ``FREE``, and the result is trimmed
    and recentred as :meth:`PlantTemplate.from_labels` does.

    Args:
        name: the template's name.
        grids: :class:`~vpp.world.grid.LabelGrid` s of one resolution whose origins lie on
            that resolution's lattice (as every ``.bt`` file of one resolution does).

    Raises:
        ValueError: naming the grid whose resolution or origin does not fit the first's.

    >>> from vpp.world.io import read_bt
    >>> plant = read_bt("plant.bt")  # doctest: +SKIP
    >>> fruits = read_bt("fruits.bt", occupied_label=Label.ROI)  # doctest: +SKIP
    >>> template = plant_from_grids("my_plant", [plant, fruits])  # doctest: +SKIP
    """
    if not grids:
        raise ValueError(f"plant_from_grids({name!r}): no grid given")
    resolution = grids[0].geometry.resolution
    for k, grid in enumerate(grids):
        geometry = grid.geometry
        if not math.isclose(geometry.resolution, resolution, rel_tol=1e-9):
            raise ValueError(
                f"plant_from_grids({name!r}): grid {k} has resolution {geometry.resolution}, grid 0 has {resolution}"
            )
        steps = np.asarray(geometry.origin) / resolution
        if not np.allclose(steps, np.rint(steps), atol=1e-6):
            raise ValueError(
                f"plant_from_grids({name!r}): grid {k}'s origin {geometry.origin} is not on the {resolution} m lattice"
            )
    merged = _merge(list(grids), resolution)
    labels = merged.labels.clone()
    labels[labels == int(Label.UNKNOWN)] = int(Label.FREE)
    return PlantTemplate.from_labels(name, labels, resolution)


def load_vg07_6(folder: str | os.PathLike[str], resolution: float = 0.01, target_height: float = 0.85) -> PlantTemplate:
    """The reference plant VG07_6 (``VG07_6.binvox`` and ``VG07_6_fruits.binvox`` in ``folder``).

    At 1 cm and 0.85 m: 48 x 63 x 85 cells, about 10,600 occupied and 1,900 ROI cells, 7 fruits.

    >>> t = load_vg07_6("../shared/data/vg07_6")  # doctest: +SKIP
    """
    folder = Path(folder)
    return load_plant(
        folder / "VG07_6.binvox",
        folder / "VG07_6_fruits.binvox",
        target_height=target_height,
        resolution=resolution,
        fruit_scale=VG07_6_FRUIT_SCALE,
        name="VG07_6",
    )


def read_fruit_boxes(path: str | os.PathLike[str]) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
    """Fruit boxes from a yaml list of ``{min: [x, y, z], max: [x, y, z]}`` (the reference's ROI files).

    >>> boxes = read_fruit_boxes("VG07_6_rois.yaml")  # doctest: +SKIP
    """
    if not Path(path).is_file():
        raise FileNotFoundError(f"no such fruit box file: {path}")
    try:
        entries = yaml.safe_load(Path(path).read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise FileFormatError(path, f"not valid yaml: {exc}") from None
    if not isinstance(entries, list):
        raise FileFormatError(path, f"expected a list of {{min, max}} boxes, got {type(entries).__name__}")
    boxes = []
    for i, entry in enumerate(entries):
        try:
            lo = tuple(float(v) for v in entry["min"])
            hi = tuple(float(v) for v in entry["max"])
        except (KeyError, TypeError, ValueError):
            raise FileFormatError(path, f"entry {i} is not {{min: [x, y, z], max: [x, y, z]}}: {entry!r}") from None
        if len(lo) != 3 or len(hi) != 3 or any(a > b for a, b in zip(lo, hi, strict=True)):
            raise FileFormatError(path, f"entry {i} is not a box with 3 coordinates and min <= max: {entry!r}")
        boxes.append((lo, hi))
    return boxes


def _is_binvox(path: str | os.PathLike[str]) -> bool:
    return Path(path).suffix.lower() == ".binvox"


def _crop_solid(grid: LabelGrid, path: str | os.PathLike[str]) -> LabelGrid:
    try:
        return crop(grid)
    except ValueError:
        raise FileFormatError(path, "holds no filled voxel") from None


def _binvox_in_metres(
    grid: LabelGrid, units: float, shift: np.ndarray, scale: float, resolution: float, samples: int | None
) -> LabelGrid:
    """A grid in file units, moved to the plant's units (``units``), shifted by ``-shift``, scaled, resampled."""
    g = grid.geometry
    moved = GridGeometry(tuple(np.asarray(g.origin) * units - shift), g.resolution * units, g.shape)  # type: ignore[arg-type]
    return resample(LabelGrid(grid.labels, moved), resolution, scale=scale, samples=samples)


def _merge(grids: Sequence[LabelGrid], resolution: float) -> LabelGrid:
    """Grids on the same lattice combined into one covering all; the higher label wins."""
    lows = [np.rint(np.asarray(g.geometry.origin) / resolution).astype(np.int64) for g in grids]
    lower = np.min(lows, axis=0)
    upper = np.max([lo + g.geometry.shape for lo, g in zip(lows, grids, strict=True)], axis=0)
    labels = torch.full(tuple(int(v) for v in upper - lower), int(Label.FREE), dtype=torch.uint8)
    for lo, g in zip(lows, grids, strict=True):
        window = tuple(slice(int(a), int(a) + n) for a, n in zip(lo - lower, g.geometry.shape, strict=True))
        labels[window] = torch.maximum(labels[window], g.labels.cpu())
    origin = tuple(float(v) * resolution for v in lower)
    return LabelGrid(labels, GridGeometry(origin, resolution, tuple(labels.shape)))  # type: ignore[arg-type]


def _mesh_bounds(path: str | os.PathLike[str]) -> np.ndarray:
    """``(2, 3)`` bounds of a mesh file, in its units (needed to scale it to a height)."""
    if not Path(path).is_file():
        raise FileNotFoundError(f"no such mesh file: {path}")
    try:
        bounds = trimesh.load(str(path)).bounds
    except Exception as exc:  # trimesh raises many types on bad files
        raise FileFormatError(path, f"cannot read mesh: {type(exc).__name__}: {exc}") from None
    if bounds is None:
        raise FileFormatError(path, "holds no geometry")
    return np.asarray(bounds, dtype=np.float64)
