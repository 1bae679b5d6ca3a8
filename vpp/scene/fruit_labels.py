"""Fruits of a plant template: the :class:`Fruit` record, and fruit ids found from ROI cells.

A template's ``fruit_index`` gives every ROI cell the id of the fruit it belongs to;
:func:`label_fruits` finds those ids from the ROI cells alone (connected components,
touching fruits split), :func:`fruit_stats` measures each id's cells into a :class:`Fruit`,
and :func:`renumber_fruits` keeps the ids consecutive after a transform.

>>> import numpy as np
>>> from vpp.world import GridGeometry
>>> roi = np.zeros((6, 1, 1), dtype=bool); roi[0:2] = roi[4:6] = True   # two 2-cell fruits
>>> index = torch.from_numpy(label_fruits(roi))
>>> index.flatten().tolist()
[1, 1, 0, 0, 2, 2]
>>> [f.centre[0] for f in fruit_stats(index, GridGeometry((0, 0, 0), 0.5, (6, 1, 1)))]
[0.5, 2.5]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy import ndimage

from vpp.world.grid import GridGeometry

__all__ = ["Fruit", "fruit_stats", "label_fruits", "renumber_fruits"]

# 26-connectivity: fruit voxels that only touch at an edge or a corner still form one fruit.
_CONNECT_26 = np.ones((3, 3, 3), dtype=bool)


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


def renumber_fruits(index: torch.Tensor, geometry: GridGeometry) -> tuple[torch.Tensor, tuple[Fruit, ...]]:
    """Fruit ids made consecutive (ids whose cells all vanished are dropped), with their stats.

    Templates call it after every re-quantization (a yaw can erase a small fruit's cells).

    >>> index = torch.zeros(5, 1, 1, dtype=torch.int16); index[0], index[3:] = 2, 5
    >>> ids, fruits = renumber_fruits(index, GridGeometry((0, 0, 0), 0.1, (5, 1, 1)))
    >>> ids.flatten().tolist(), [f.num_cells for f in fruits]
    ([1, 0, 0, 2, 2], [1, 2])
    """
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
