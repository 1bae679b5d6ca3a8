"""Plant templates from files: binvox or mesh plants with their fruit files, OctoMap grids, VG07_6.

:func:`load_plant` reads a plant file (binvox or any mesh trimesh reads) and, optionally,
a second file holding only its fruits, scales both to metres and resamples them to one
resolution; :func:`plant_from_grids` merges voxel grids already on one lattice (such as
OctoMap ``.bt`` files); :func:`load_vg07_6` and :data:`VG07_6_FRUIT_SCALE` know the
reference plant's files (from the public repository zengxyu/vpp-learning), and
:func:`read_fruit_boxes` reads its fruit boxes.

>>> import torch
>>> from vpp.world import GridGeometry, Label, LabelGrid
>>> stem = LabelGrid.empty(GridGeometry((0.0, 0.0, 0.0), 0.1, (1, 1, 5)), fill=Label.OCCUPIED)
>>> fruit = LabelGrid.empty(GridGeometry((0.1, 0.0, 0.2), 0.1, (1, 1, 2)), fill=Label.ROI)
>>> t = plant_from_grids("toy", [stem, fruit])
>>> t.shape, t.num_fruits
((2, 1, 5), 1)
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch
import trimesh
import yaml

from vpp.scene.templates import PlantTemplate, SourceFrame
from vpp.world.grid import GridGeometry, LabelGrid
from vpp.world.io import FileFormatError, crop, load_mesh, read_binvox, resample
from vpp.world.labels import Label

__all__ = ["VG07_6_FRUIT_SCALE", "load_plant", "load_vg07_6", "plant_from_grids", "read_fruit_boxes"]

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
    Fruits are the ROI components, touching ones split (:func:`~vpp.scene.fruit_labels.label_fruits`).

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
    The files are in the public reference repository github.com/zengxyu/vpp-learning
    (``data/VG07_6.binvox`` and ``VG07_6_fruits.binvox``).

    >>> t = load_vg07_6("data/vg07_6")  # doctest: +SKIP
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
