"""OctoMap binary octrees (``.bt``): read into and write from :class:`LabelGrid`.

The layout is OctoMap's (``AbstractOcTree::readHeader``, ``OccupancyOcTreeBase::
readBinaryNode`` / ``writeBinaryNode``): an ASCII header ::

    # Octomap OcTree binary file
    # (comment lines)
    id OcTree
    size <number of nodes>
    res <resolution in metres>
    data

then the tree, depth first from the root, two bytes per inner node: the 2-bit codes of its
children 0-3 then 4-7 (bit pair ``2i, 2i+1`` of each byte): ``0`` absent (unknown), ``1``
(bit ``2i``) free leaf, ``2`` (bit ``2i+1``) occupied leaf, ``3`` inner node, whose own two
bytes follow, in child order, after the parent's. The tree is 16 levels deep; the cell of
key ``k`` (per axis, 0..65535) spans ``[(k - 32768), (k - 32768) + 1) * res``, and child
index bit 0 is x, bit 1 y, bit 2 z. A leaf above depth 16 (pruned) covers ``2**(16 - depth)``
cells per axis.

>>> import os, tempfile
>>> from vpp.world.grid import GridGeometry, LabelGrid
>>> path = os.path.join(tempfile.mkdtemp(), "demo.bt")
>>> grid = LabelGrid.empty(GridGeometry((0.0, 0.0, 0.0), 0.01, (4, 4, 4)))
>>> grid.labels[1, 2, 3] = int(Label.OCCUPIED)
>>> write_bt(path, grid)
>>> read_bt(path).count(Label.OCCUPIED)
1
"""

from __future__ import annotations

import math
import os

import numba
import numpy as np
import torch

from vpp.world.grid import GridGeometry, LabelGrid
from vpp.world.io.errors import FileFormatError, atomic_write, header_lines, read_bytes
from vpp.world.labels import Label

__all__ = ["read_bt", "write_bt"]

MAGIC = b"# Octomap OcTree binary file"
TREE_DEPTH = 16
KEY_CENTER = 1 << (TREE_DEPTH - 1)  # 32768: key of the cell whose min corner is the origin
# Tree types whose binary stream is plain occupancy (colour and time stamps live only in .ot files).
TREE_IDS = ("OcTree", "1", "ColorOcTree", "OcTreeStamped")
DEFAULT_MAX_CELLS = 200_000_000

# The 2-bit child codes.
_ABSENT, _FREE, _OCCUPIED, _INNER = 0, 1, 2, 3

# Walk results (negative: the stream is inconsistent).
_TRUNCATED, _TOO_DEEP = -1, -2


def read_bt(
    path: str | os.PathLike[str], occupied_label: Label = Label.OCCUPIED, max_cells: int = DEFAULT_MAX_CELLS
) -> LabelGrid:
    """Read an OctoMap ``.bt`` file as a grid at the file's resolution.

    The grid is the bounding box of the known (free or occupied) leaves, on OctoMap's key
    grid (its origin is ``(k - 32768) * res``); pruned leaves are expanded to cells, unknown
    cells inside the box are ``UNKNOWN``.

    Args:
        path: the ``.bt`` file.
        occupied_label: label of occupied cells (``Label.ROI`` for a file of fruit voxels).
        max_cells: refuse a box of more cells than this: a pruned free node near the root
            would otherwise expand to billions of cells.

    Raises:
        FileFormatError: malformed header or tree, or a box over ``max_cells`` (a
            ``ValueError``; the message names the file).
        FileNotFoundError: no file at ``path``.

    >>> fruits = read_bt("VG07_6_fruits_0.01.bt", occupied_label=Label.ROI)  # doctest: +SKIP
    """
    data = read_bytes(path)
    resolution, size, start = _read_header(path, data)
    tree = np.frombuffer(data, dtype=np.uint8, offset=start)
    if size == 0:
        # OctoMap writes no tree for an empty map (and reads none).
        if len(tree):
            raise FileFormatError(path, f"{len(tree)} bytes of data after an empty tree (size 0)")
        raise FileFormatError(path, "holds an empty tree: no known cell to make a grid of")

    lower = np.full(3, np.iinfo(np.int64).max, dtype=np.int64)
    upper = np.full(3, -1, dtype=np.int64)
    end, nodes = _walk(tree, lower, upper, np.zeros((1, 1, 1), dtype=np.uint8), 0, False)
    if end == _TRUNCATED:
        raise FileFormatError(path, f"tree data truncated ({len(tree)} bytes after the header)")
    if end == _TOO_DEEP:
        raise FileFormatError(path, f"inconsistent tree bits: an inner node below depth {TREE_DEPTH}")
    if end != len(tree):
        raise FileFormatError(path, f"{len(tree) - end} bytes of trailing garbage after the tree")
    if nodes != size:
        raise FileFormatError(path, f"header says size {size} but the tree has {nodes} nodes")
    if upper[0] < 0:
        raise FileFormatError(path, "tree holds no known (free or occupied) cell")

    shape = tuple(int(v) for v in upper - lower)
    cells = math.prod(shape)
    if cells > max_cells:
        raise FileFormatError(
            path, f"known cells span {shape} = {cells:,} cells at {resolution} m, over max_cells={max_cells:,}"
        )
    labels = np.zeros(shape, dtype=np.uint8)  # Label.UNKNOWN
    _walk(tree, lower, upper, labels, int(occupied_label), True)
    origin = tuple(float(k - KEY_CENTER) * resolution for k in lower)
    return LabelGrid(torch.from_numpy(labels), GridGeometry(origin, resolution, shape))  # type: ignore[arg-type]


def write_bt(path: str | os.PathLike[str], grid: LabelGrid) -> None:
    """Write ``grid`` as an OctoMap ``.bt`` file, atomically.

    OCCUPIED and ROI cells become occupied leaves, FREE free leaves, UNKNOWN is left out.
    Eight leaf siblings of one state are merged into their parent, level after level, as
    OctoMap's ``prune`` does, so the file is the one OctoMap would write for this map.

    Raises:
        ValueError: the grid's origin is not a multiple of its resolution (OctoMap cells
            lie on the key grid), or the grid leaves OctoMap's key range.

    >>> write_bt("scene.bt", grid)  # doctest: +SKIP
    """
    geometry = grid.geometry
    res = geometry.resolution
    ratio = np.asarray(geometry.origin, dtype=np.float64) / res
    if not np.allclose(ratio, np.round(ratio), rtol=0.0, atol=1e-6):
        raise ValueError(
            f"write_bt: grid origin {geometry.origin} is not a multiple of the resolution {res} "
            f"(origin / resolution = {tuple(ratio.tolist())}); OctoMap cells lie on that grid"
        )
    first = np.round(ratio).astype(np.int64) + KEY_CENTER
    last = first + np.asarray(geometry.shape) - 1
    if (first < 0).any() or (last >= 2 * KEY_CENTER).any():
        raise ValueError(
            f"write_bt: grid {geometry.origin} + {geometry.shape} cells of {res} m leaves OctoMap's key range "
            f"(+-{KEY_CENTER} cells around the origin)"
        )

    labels = grid.labels.cpu().numpy()
    codes = np.zeros(labels.shape, dtype=np.uint8)
    codes[labels == Label.FREE] = _FREE
    codes[(labels == Label.OCCUPIED) | (labels == Label.ROI)] = _OCCUPIED
    fields, size = _build_tree(codes, first)

    header = (
        f"{MAGIC.decode()}\n"
        "# (feel free to add / change comments, but leave the first line as it is!)\n#\n"
        f"id OcTree\nsize {size}\nres {res!r}\ndata\n"
    ).encode()
    atomic_write(path, lambda f: (f.write(header), f.write(fields.astype("<u2").tobytes())))


def _read_header(path: str | os.PathLike[str], data: bytes) -> tuple[float, int, int]:
    """``(resolution, size, offset of the tree data)``, parsed as OctoMap's readHeader does."""
    first_end = data.find(b"\n")
    if not data.startswith(MAGIC):
        shown = data[: first_end if 0 <= first_end < 80 else 80]
        raise FileFormatError(path, f"not an OctoMap binary file: first line {shown!r}, expected {MAGIC!r}")
    pos = first_end + 1 if first_end >= 0 else len(data)
    fields: dict[str, str] = {}
    for line, after in header_lines(path, data, pos):
        if line.startswith("#"):
            continue
        key, _, value = line.partition(" ")
        if key == "data":
            pos = after
            break
        if key in ("id", "size", "res"):
            fields[key] = value.strip()
        # OctoMap skips (with a warning) keywords it does not know; so do we.
    for key in ("id", "size", "res"):
        if not fields.get(key):
            raise FileFormatError(path, f"header lacks the '{key}' line")
    if fields["id"] not in TREE_IDS:
        raise FileFormatError(path, f"unsupported tree type 'id {fields['id']}' (expected one of {TREE_IDS})")
    try:
        size = int(fields["size"])
        resolution = float(fields["res"])
    except ValueError:
        raise FileFormatError(path, f"bad header value 'size {fields['size']}' or 'res {fields['res']}'") from None
    if size < 0:
        raise FileFormatError(path, f"negative tree size {size}")
    if not (math.isfinite(resolution) and resolution > 0):
        raise FileFormatError(path, f"resolution must be positive, got 'res {fields['res']}'")
    return resolution, size, pos


@numba.njit(cache=True)
def _walk(
    tree: np.ndarray, lower: np.ndarray, upper: np.ndarray, labels: np.ndarray, occupied: int, fill: bool
) -> tuple[int, int]:
    """Decode the depth-first stream; returns ``(bytes used or a negative error, number of nodes)``.

    Without ``fill``, widens ``[lower, upper)`` to the keys of every known leaf; with it, writes
    FREE / ``occupied`` into ``labels`` (whose cell 0 is key ``lower``).
    """
    # One stack frame per depth: the node's child codes, key prefix, next child to visit.
    codes = np.zeros(TREE_DEPTH + 1, dtype=np.int64)
    prefix = np.zeros((TREE_DEPTH + 1, 3), dtype=np.int64)
    next_child = np.zeros(TREE_DEPTH + 1, dtype=np.int64)
    n = tree.shape[0]
    if n < 2:
        return _TRUNCATED, 0
    pos = 2
    nodes = 1
    depth = 0
    codes[0] = tree[0] | (np.int64(tree[1]) << 8)
    while True:
        # Entering the node at `depth` (next_child == 0): count and place its leaf children.
        if next_child[depth] == 0:
            span = 1 << (TREE_DEPTH - depth - 1)  # cells per axis of a child
            for i in range(8):
                code = (codes[depth] >> (2 * i)) & 3
                if code == _ABSENT:
                    continue
                nodes += 1
                if code == _INNER:
                    continue
                kx = (prefix[depth, 0] * 2 + (i & 1)) * span
                ky = (prefix[depth, 1] * 2 + ((i >> 1) & 1)) * span
                kz = (prefix[depth, 2] * 2 + ((i >> 2) & 1)) * span
                if not fill:
                    lower[0] = min(lower[0], kx)
                    lower[1] = min(lower[1], ky)
                    lower[2] = min(lower[2], kz)
                    upper[0] = max(upper[0], kx + span)
                    upper[1] = max(upper[1], ky + span)
                    upper[2] = max(upper[2], kz + span)
                else:
                    value = 1 if code == _FREE else occupied
                    x0 = kx - lower[0]
                    y0 = ky - lower[1]
                    z0 = kz - lower[2]
                    labels[x0 : x0 + span, y0 : y0 + span, z0 : z0 + span] = value
        # Descend into the next inner child, or climb back when there is none.
        i = next_child[depth]
        while i < 8 and ((codes[depth] >> (2 * i)) & 3) != _INNER:
            i += 1
        if i == 8:
            if depth == 0:
                return pos, nodes
            depth -= 1
            continue
        next_child[depth] = i + 1
        if depth + 1 >= TREE_DEPTH:
            return _TOO_DEEP, nodes  # a depth-16 cell cannot have children
        if pos + 2 > n:
            return _TRUNCATED, nodes
        child = depth + 1
        codes[child] = tree[pos] | (np.int64(tree[pos + 1]) << 8)
        pos += 2
        prefix[child, 0] = prefix[depth, 0] * 2 + (i & 1)
        prefix[child, 1] = prefix[depth, 1] * 2 + ((i >> 1) & 1)
        prefix[child, 2] = prefix[depth, 2] * 2 + ((i >> 2) & 1)
        next_child[child] = 0
        depth = child


def _build_tree(codes: np.ndarray, first_key: np.ndarray) -> tuple[np.ndarray, int]:
    """The inner nodes' 16-bit child fields in OctoMap's stream order, and the node count.

    ``codes`` holds the leaf code of each cell (0 unknown, 1 free, 2 occupied), cell 0 at
    key ``first_key``. Builds the tree bottom up on dense arrays, one level at a time: each
    2x2x2 block of children becomes a leaf (eight equal leaves: OctoMap's prune), absent
    (eight absent children) or an inner node with a child field.
    """
    offset = first_key.astype(np.int64)
    depths, prefixes, fields = [], [], []
    size = 1  # the root
    for depth in range(TREE_DEPTH, 0, -1):
        # Pad so that blocks of siblings start at even keys and the length is even.
        before = offset % 2
        after = (np.asarray(codes.shape) + before) % 2
        if before.any() or after.any():
            codes = np.pad(codes, list(zip(before, after, strict=True)))
        offset = offset - before
        nx, ny, nz = (s // 2 for s in codes.shape)
        # Last axis = child index (z, y, x bits, x lowest).
        children = codes.reshape(nx, 2, ny, 2, nz, 2).transpose(0, 2, 4, 5, 3, 1).reshape(nx, ny, nz, 8)
        head = children[..., 0]
        uniform = (children == head[..., None]).all(axis=-1)
        leaf = uniform & ((head == _FREE) | (head == _OCCUPIED))
        inner = ~uniform | (head == _INNER)
        parents = np.where(leaf, head, np.where(inner, _INNER, _ABSENT)).astype(np.uint8)
        where = np.nonzero(inner)
        kids = children[where].astype(np.uint16)
        fields.append((kids << (2 * np.arange(8, dtype=np.uint16))).sum(axis=1, dtype=np.uint16))
        prefixes.append(np.stack(where, axis=1).astype(np.int64) + offset // 2)
        depths.append(np.full(len(kids), depth - 1, dtype=np.int64))
        size += int(np.count_nonzero(kids))
        codes, offset = parents, offset // 2
    if codes[0, 0, 0] != _INNER:
        # No known cell at all: OctoMap writes an empty tree (size 0, no data).
        return np.zeros(0, dtype=np.uint16), 0
    depth = np.concatenate(depths)
    prefix = np.concatenate(prefixes)
    # Depth-first, children in index order = Morton order of the nodes' first cells, parents first.
    keys = prefix << (TREE_DEPTH - depth)[:, None]
    morton = _spread_bits(keys[:, 0]) | (_spread_bits(keys[:, 1]) << 1) | (_spread_bits(keys[:, 2]) << 2)
    order = np.lexsort((depth, morton))
    return np.concatenate(fields)[order], size


def _spread_bits(v: np.ndarray) -> np.ndarray:
    """Insert two zero bits between the (up to 21) bits of each value: one axis of a Morton code."""
    v = v.astype(np.uint64) & np.uint64(0x1FFFFF)
    for shift, mask in (
        (32, 0x1F00000000FFFF),
        (16, 0x1F0000FF0000FF),
        (8, 0x100F00F00F00F00F),
        (4, 0x10C30C30C30C30C3),
        (2, 0x1249249249249249),
    ):
        v = (v | (v << np.uint64(shift))) & np.uint64(mask)
    return v
