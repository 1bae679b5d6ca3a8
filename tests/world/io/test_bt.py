"""OctoMap .bt: maps OctoMap writes, round trips, OctoMap's own pruning and OctoMap's acceptance.

The format tests read maps that OctoMap itself writes (its ``binvox2bt``, from a binvox the
tests write: the ``fruit_bt`` and ``octomap_bt`` fixtures of tests/conftest.py). The tests
named ``test_real_*`` check the reference plant VG07_6's own files (the ``vg07_6`` fixture).
"""

from __future__ import annotations

import re
import subprocess
import time

import numpy as np
import pytest
import torch
import yaml

from vpp.world import GridGeometry, Label, LabelGrid
from vpp.world.io import FileFormatError, crop, read_binvox, read_bt, write_bt

BT = "VG07_6_fruits_0.01.bt"


def known_box(labels: np.ndarray) -> tuple[slice, ...]:
    """Bounding box of the known (non-UNKNOWN) cells."""
    known = np.argwhere(labels != Label.UNKNOWN)
    return tuple(slice(a, b + 1) for a, b in zip(known.min(0), known.max(0), strict=True))


def random_grid(seed: int, shape=(37, 22, 19), origin=(-0.13, 0.07, -0.02), res=0.01) -> LabelGrid:
    """A grid with large uniform blocks (prunable at several levels), noise and unknown holes."""
    rng = np.random.default_rng(seed)
    labels = np.full(shape, int(Label.FREE), dtype=np.uint8)
    labels[:16, :16, :16] = Label.OCCUPIED
    labels[20:, 4:12, 2:10] = Label.ROI
    noise = rng.random(shape) < 0.05
    labels[noise] = rng.integers(0, 4, int(noise.sum()))
    labels[-5:, -5:, :] = Label.UNKNOWN
    return LabelGrid(torch.from_numpy(labels), GridGeometry(origin, res, shape))


def test_real_fruit_map_lies_in_the_roi_boxes(vg07_6):
    grid = read_bt(vg07_6 / BT, occupied_label=Label.ROI)
    res = grid.geometry.resolution
    assert res == pytest.approx(0.01)
    # The origin is on OctoMap's key grid: (key - 32768) * res.
    ratio = np.asarray(grid.geometry.origin) / res
    assert np.allclose(ratio, np.round(ratio), atol=1e-6)
    assert grid.count(Label.OCCUPIED) == 0 and grid.count(Label.FREE) == 0  # a fruit-only map

    centres = grid.geometry.cell_to_world(grid.cells_with(Label.ROI)).numpy()
    boxes = [
        (np.array(b["min"]), np.array(b["max"])) for b in yaml.safe_load((vg07_6 / "VG07_6_rois.yaml").read_text())
    ]
    assert len(boxes) == 7
    # Distance (max norm) from each occupied cell centre to the nearest ROI box.
    outside = np.min([np.maximum(np.maximum(lo - centres, centres - hi), 0).max(axis=1) for lo, hi in boxes], axis=0)
    # Measured on this file: 1618 of 1656 centres within half a cell of a box, all 1656 within one
    # cell (the farthest 7.5-10 mm out): the fruit voxels are conservative, the boxes are not.
    assert (outside <= res / 2 + 1e-9).mean() >= 0.97
    assert (outside <= res + 1e-9).all()
    # Every box holds fruit: at least 100 centres each (measured: 155 to 588 per fruit).
    for lo, hi in boxes:
        assert ((centres >= lo - res / 2) & (centres <= hi + res / 2)).all(axis=1).sum() >= 100
    # Range from the reference implementation: ~1,970 ROI cells for the plant at 1 cm (7 fruits);
    # this map holds 1,656 (the fruit binvox's count). A factor ~1.3 either way allows for the
    # two voxelisations differing, but not for a lost fruit or a doubled map.
    assert 1_400 <= grid.count(Label.ROI) <= 2_600


def test_octomap_map_of_a_binvox_reads_as_its_voxels(fruit_files, fruit_bt):
    grid = read_bt(fruit_bt, occupied_label=Label.ROI)
    res = grid.geometry.resolution
    assert res == pytest.approx(0.01)
    # The origin is on OctoMap's key grid: (key - 32768) * res.
    ratio = np.asarray(grid.geometry.origin) / res
    assert np.allclose(ratio, np.round(ratio), atol=1e-6)
    # binvox2bt marks only the filled voxels: a fruit-only map, the rest unknown.
    assert grid.count(Label.OCCUPIED) == 0 and grid.count(Label.FREE) == 0
    # The binvox is already in metres on the 1 cm lattice: no resampling, the same cells.
    fruits = crop(read_binvox(fruit_files.binvox, label=Label.ROI), labels=(Label.ROI,))
    assert fruits.geometry.shape == grid.geometry.shape
    assert np.allclose(fruits.geometry.origin, grid.geometry.origin, atol=1e-9)
    assert torch.equal(fruits.labels == Label.ROI, grid.labels == Label.ROI)
    assert grid.count(Label.ROI) == int(fruit_files.occupied.sum())


def test_octomap_map_with_free_space_reads_as_the_whole_cube(fruit_files, octomap_bt, tmp_path):
    path = octomap_bt(fruit_files.binvox, tmp_path / "free.bt", mark_free=True)
    grid = read_bt(path)
    assert grid.geometry.shape == fruit_files.occupied.shape
    assert np.allclose(grid.geometry.origin, fruit_files.origin, atol=1e-9)
    assert np.array_equal(grid.labels.numpy() == Label.OCCUPIED, fruit_files.occupied)
    assert np.array_equal(grid.labels.numpy() == Label.FREE, ~fruit_files.occupied)


@pytest.mark.parametrize("mark_free", [False, True], ids=["occupied_only", "with_free"])
def test_octomap_file_rewritten_byte_for_byte(fruit_files, octomap_bt, tmp_path, mark_free):
    # OctoMap wrote the file: rebuilding the tree from its cells must give the same
    # pruning, node order and header, hence the same bytes.
    written = octomap_bt(fruit_files.binvox, tmp_path / "octomap.bt", mark_free=mark_free)
    out = tmp_path / "again.bt"
    write_bt(out, read_bt(written))
    assert out.read_bytes() == written.read_bytes()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_round_trip(tmp_path, seed):
    grid = random_grid(seed)
    path = tmp_path / "g.bt"
    write_bt(path, grid)
    back = read_bt(path, occupied_label=Label.ROI)
    src = grid.labels.numpy()
    box = known_box(src)
    expected = src[box].copy()
    expected[expected == Label.OCCUPIED] = Label.ROI
    assert back.geometry.shape == expected.shape
    assert np.array_equal(back.labels.numpy(), expected)
    lo = [s.start for s in box]
    assert np.allclose(back.geometry.origin, np.asarray(grid.geometry.origin) + np.asarray(lo) * 0.01, atol=1e-9)


def test_pruning_collapses_aligned_blocks(tmp_path):
    # 16^3 free cells starting at key 32768 collapse into one leaf at depth 12: the root and
    # 11 more inner nodes on the way down, 13 nodes in all, 2 bytes per inner node.
    grid = LabelGrid.empty(GridGeometry((0.0, 0.0, 0.0), 0.05, (16, 16, 16)))
    path = tmp_path / "block.bt"
    write_bt(path, grid)
    data = path.read_bytes()
    assert b"\nsize 13\n" in data
    assert len(data) - data.index(b"data\n") - len(b"data\n") == 2 * 12
    # One cell off the key grid's 16-blocks, the same cube cannot collapse into a single leaf.
    shifted = LabelGrid.empty(GridGeometry((0.05, 0.0, 0.0), 0.05, (16, 16, 16)))
    write_bt(path, shifted)
    assert b"\nsize 13\n" not in path.read_bytes()
    assert read_bt(path).count(Label.FREE) == 16**3


def test_write_rejects_off_grid_origin_and_key_range(tmp_path):
    grid = LabelGrid.empty(GridGeometry((0.005, 0.0, 0.0), 0.01, (2, 2, 2)))
    with pytest.raises(ValueError, match=re.escape("0.005")):
        write_bt(tmp_path / "x.bt", grid)
    far = LabelGrid.empty(GridGeometry((400.0, 0.0, 0.0), 0.01, (2, 2, 2)))  # key 72768 > 65535
    with pytest.raises(ValueError, match="key range"):
        write_bt(tmp_path / "x.bt", far)
    assert not (tmp_path / "x.bt").exists()
    assert list(tmp_path.iterdir()) == []  # no temporary file left behind


def test_all_unknown_grid_writes_an_empty_tree(tmp_path):
    grid = LabelGrid.empty(GridGeometry((0.0, 0.0, 0.0), 0.01, (3, 3, 3)), fill=Label.UNKNOWN)
    path = tmp_path / "empty.bt"
    write_bt(path, grid)
    assert path.read_bytes().endswith(b"size 0\nres 0.01\ndata\n")
    with pytest.raises(FileFormatError, match="empty tree"):
        read_bt(path)


def test_huge_pruned_node_is_refused(tmp_path):
    # Root whose child 0 is a free leaf at depth 1: 32768^3 cells.
    path = tmp_path / "huge.bt"
    path.write_bytes(b"# Octomap OcTree binary file\nid OcTree\nsize 2\nres 0.1\ndata\n\x01\x00")
    with pytest.raises(ValueError, match=re.escape(str(path)) + ".*32768"):
        read_bt(path)
    # A depth-13 free leaf (8^3 cells) passes the default guard but not a tighter one.
    small = tmp_path / "small.bt"
    small.write_bytes(
        b"# Octomap OcTree binary file\nid OcTree\nsize 14\nres 0.1\ndata\n" + b"\x03\x00" * 12 + b"\x01\x00"
    )
    assert read_bt(small).count(Label.FREE) == 8**3
    with pytest.raises(ValueError, match="max_cells"):
        read_bt(small, max_cells=100)


def test_large_grid_is_fast(tmp_path):
    # 400 x 400 x 150 cells (24 M): ground, free air, blocks of plants, 1 % scattered hits, unknown corner.
    rng = np.random.default_rng(0)
    labels = np.full((400, 400, 150), int(Label.FREE), dtype=np.uint8)
    labels[:, :, 0] = Label.OCCUPIED
    for x, y in rng.integers(0, 380, (20, 2)):
        labels[x : x + 20, y : y + 20, 20:100] = Label.ROI
    labels[rng.random(labels.shape) < 0.01] = Label.OCCUPIED
    labels[:50, :50] = Label.UNKNOWN
    grid = LabelGrid(torch.from_numpy(labels), GridGeometry((-2.0, -2.0, 0.0), 0.01, labels.shape))
    start = time.perf_counter()
    write_bt(tmp_path / "big.bt", grid)
    back = read_bt(tmp_path / "big.bt")
    elapsed = time.perf_counter() - start
    assert back.geometry.shape == (400, 400, 150)
    assert back.count(Label.OCCUPIED) == int(np.isin(labels, (Label.OCCUPIED, Label.ROI)).sum())
    assert elapsed < 15.0  # about 1 s on one core; generous for loaded CI machines


def test_octomap_reads_our_files(tmp_path, octomap_tool, fruit_bt):
    """OctoMap's convert_octree reads each file (header, tree, node count) and writes it back:
    it must succeed and, having pruned the tree itself, write exactly our bytes."""
    tool = octomap_tool("convert_octree")
    files = []
    for seed in (0, 1):
        files.append(tmp_path / f"ours_{seed}.bt")
        write_bt(files[-1], random_grid(seed))
    files.append(tmp_path / "fruits_ours.bt")
    write_bt(files[-1], read_bt(fruit_bt))
    for path in files:
        out = path.with_name(path.stem + "_octomap.bt")
        run = subprocess.run([tool, str(path), str(out)], capture_output=True, text=True, timeout=60)
        assert run.returncode == 0, run.stdout + run.stderr
        assert out.read_bytes() == path.read_bytes()
    # And it does reject a file whose header size disagrees with the tree.
    bad = tmp_path / "bad.bt"
    bad.write_bytes(files[0].read_bytes().replace(b"\nsize ", b"\nsize 1", 1))
    run = subprocess.run([tool, str(bad), str(tmp_path / "bad_out.bt")], capture_output=True, text=True, timeout=60)
    assert run.returncode != 0
