"""binvox: reading files the tests write, round trips, resampling to 1 cm, and the reference plant's files.

The format tests read files written by the tests' own binvox writer (``write_binvox_file``
in tests/conftest.py); the tests named ``test_plant_*`` and ``test_fruit_file`` check the
reference plant VG07_6's own numbers and need its files (the ``vg07_6`` fixture).
"""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
import torch

from vpp.world import GridGeometry, Label, LabelGrid
from vpp.world.io import FileFormatError, crop, read_binvox, resample, write_binvox

INCH = 0.0254  # VG07_6.binvox's unit, in metres (see test_plant_is_in_inches)


def test_header_and_voxels_of_a_written_file(tmp_path, write_binvox_file):
    # VG07_6's header values (inches, off any lattice), a small random cube of voxels.
    occupied = np.random.default_rng(5).random((8, 8, 8)) < 0.3
    path = write_binvox_file(tmp_path / "p.binvox", occupied, (-12.3322, -9.7141, -1.45449), 32.9527)
    grid = read_binvox(path)
    assert grid.geometry.shape == (8, 8, 8)
    assert grid.geometry.origin == pytest.approx((-12.3322, -9.7141, -1.45449))
    assert grid.geometry.resolution == pytest.approx(32.9527 / 8)
    assert np.array_equal(grid.labels.numpy() == Label.OCCUPIED, occupied)
    assert grid.count(Label.FREE) == int((~occupied).sum())
    assert np.array_equal(read_binvox(path, label=Label.ROI).labels.numpy() == Label.ROI, occupied)


def test_a_fruit_file_on_the_centimetre_lattice_reads_in_place(fruit_files):
    fruits = read_binvox(fruit_files.binvox, label=Label.ROI)
    assert fruits.geometry.shape == fruit_files.occupied.shape
    assert fruits.geometry.resolution == pytest.approx(fruit_files.resolution)
    assert fruits.geometry.origin == pytest.approx(fruit_files.origin)
    assert np.array_equal(fruits.labels.numpy() == Label.ROI, fruit_files.occupied)
    assert fruits.count(Label.OCCUPIED) == 0


def test_a_plant_in_inches_at_one_centimetre(tmp_path, write_binvox_file):
    """What test_plant_at_one_centimetre checks of VG07_6, on a made plant in inches: the
    resampled grid lies on the 1 cm lattice and every file voxel lands in an occupied cell."""
    occupied = np.zeros((24, 24, 24), dtype=bool)
    occupied[11:13, 11:13, :20] = True  # a stem
    occupied[4:20, 12, 14] = True  # a one-voxel-thin branch
    occupied[6:9, 5:9, 15:18] = True  # a leaf
    path = write_binvox_file(tmp_path / "inches.binvox", occupied, (-3.1, -2.9, -0.37), 12.0)
    plant = read_binvox(path)
    for samples in (2, None):
        grid = crop(resample(plant, 0.01, scale=INCH, samples=samples))
        ratio = np.asarray(grid.geometry.origin) / 0.01
        assert np.allclose(ratio, np.round(ratio), atol=1e-6)
        centres = plant.geometry.cell_to_world(plant.cells_with(Label.OCCUPIED)) * INCH
        cells = grid.geometry.world_to_cell(centres)
        assert bool(grid.geometry.contains_cell(cells).all())
        assert bool((grid.labels[tuple(cells.T)] == Label.OCCUPIED).all())
    # 20 voxels of 0.5 in: the stem is 25.4 cm tall, 26 cells at most with the lattice's slack.
    assert 25 <= grid.geometry.shape[2] <= 27


def test_plant_header_geometry(vg07_6):
    plant = read_binvox(vg07_6 / "VG07_6.binvox")
    # Header: dim 256, translate -12.3322 -9.7141 -1.45449, scale 32.9527 (file units).
    assert plant.geometry.shape == (256, 256, 256)
    assert plant.geometry.origin == pytest.approx((-12.3322, -9.7141, -1.45449))
    assert plant.geometry.resolution == pytest.approx(32.9527 / 256)
    assert plant.count(Label.OCCUPIED) + plant.count(Label.FREE) == 256**3
    assert plant.count(Label.OCCUPIED) == 75_370  # measured; a decoding slip changes it


def test_plant_is_in_inches(vg07_6):
    """The fruit file is in metres; scaled by 0.0254 the plant's voxels cover its fruit cells.

    Measured share of fruit cells on plant cells: 0.90 at 0.0254 m per unit, 0.36 at 0.02 and
    0.38 at 0.03; in centimetres (0.01) the plant would be a third of the fruits' size.
    """
    fruits = read_binvox(vg07_6 / "VG07_6_fruits.binvox", label=Label.ROI)
    fruit_keys = fruits.cells_with(Label.ROI).numpy() + np.round(np.asarray(fruits.geometry.origin) / 0.01).astype(int)
    plant = read_binvox(vg07_6 / "VG07_6.binvox")

    def covered(scale: float) -> float:
        grid = resample(plant, 0.01, scale=scale)
        idx = fruit_keys - np.round(np.asarray(grid.geometry.origin) / 0.01).astype(int)
        inside = ((idx >= 0) & (idx < grid.geometry.shape)).all(axis=1)
        hit = grid.labels.numpy()[tuple(idx[inside].T)] == Label.OCCUPIED
        return hit.sum() / len(fruit_keys)

    assert covered(INCH) > 0.85
    assert covered(0.02) < 0.6 and covered(0.03) < 0.6


def test_plant_at_one_centimetre(vg07_6):
    """Reference: the plant at 1 cm is 48 x 63 x 85 cells with ~11,300 occupied.

    Measured here (inches to metres): nearest-neighbour with 2 samples per voxel edge gives
    47 x 61 x 83 cells and 11,402 occupied; exact overlap 47 x 61 x 84 and 13,540. Bounds: 3
    cells per axis, 10 % on the count with samples=2, 30 % with overlap.
    """
    plant = read_binvox(vg07_6 / "VG07_6.binvox")
    sampled = crop(resample(plant, 0.01, scale=INCH, samples=2))
    assert np.all(np.abs(np.subtract(sampled.geometry.shape, (48, 63, 85))) <= 3)
    assert abs(sampled.count(Label.OCCUPIED) - 11_300) <= 1_130
    overlap = crop(resample(plant, 0.01, scale=INCH))
    assert np.all(np.abs(np.subtract(overlap.geometry.shape, (48, 63, 85))) <= 3)
    assert sampled.count(Label.OCCUPIED) <= overlap.count(Label.OCCUPIED) <= 1.3 * 11_300
    # Origins on the 1 cm grid, so the plant stamps into a world without resampling again.
    ratio = np.asarray(overlap.geometry.origin) / 0.01
    assert np.allclose(ratio, np.round(ratio), atol=1e-6)
    # Solids stay solid: every plant voxel centre lies in an occupied 1 cm cell, either way.
    centres = plant.geometry.cell_to_world(plant.cells_with(Label.OCCUPIED)) * INCH
    for grid in (sampled, overlap):
        cells = grid.geometry.world_to_cell(centres)
        assert bool(grid.geometry.contains_cell(cells).all())
        assert bool((grid.labels[tuple(cells.T)] == Label.OCCUPIED).all())


def test_fruit_file(vg07_6):
    fruits = read_binvox(vg07_6 / "VG07_6_fruits.binvox", label=Label.ROI)
    assert fruits.geometry.shape == (200, 200, 200)
    assert fruits.geometry.resolution == pytest.approx(0.01)
    assert fruits.geometry.origin == pytest.approx((-1.0, -1.0, -1.0))
    assert fruits.count(Label.ROI) == 1_656  # as many as the OctoMap file made from it (test_bt)
    assert fruits.count(Label.OCCUPIED) == 0


def test_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    labels = rng.integers(0, 4, (30, 17, 9)).astype(np.uint8)
    labels[:, :8, :] = Label.ROI  # long runs: counts split at 255
    grid = LabelGrid(torch.from_numpy(labels), GridGeometry((-0.3, 1.25, 0.1), 0.02, labels.shape))
    path = tmp_path / "g.binvox"
    write_binvox(path, grid)
    back = read_binvox(path, label=Label.ROI)
    assert back.geometry.shape == (30, 30, 30)  # cube of the largest side, padded high
    assert back.geometry.origin == pytest.approx(grid.geometry.origin)
    assert back.geometry.resolution == pytest.approx(0.02)
    got = back.labels.numpy()
    solid = np.isin(labels, (Label.OCCUPIED, Label.ROI))
    assert np.array_equal(got[:30, :17, :9] == Label.ROI, solid)
    assert np.all(got[:30, :17, :9][~solid] == Label.FREE)
    assert np.all(got[:, 17:] == Label.FREE) and np.all(got[:, :, 9:] == Label.FREE)

    write_binvox(path, grid, labels=(Label.ROI,))
    assert np.array_equal(read_binvox(path).labels.numpy()[:30, :17, :9] == Label.OCCUPIED, labels == Label.ROI)


def test_run_lengths_are_split_at_255(tmp_path):
    grid = LabelGrid.empty(GridGeometry((0.0, 0.0, 0.0), 1.0, (10, 10, 10)), fill=Label.OCCUPIED)
    path = tmp_path / "full.binvox"
    write_binvox(path, grid)
    data = path.read_bytes()
    runs = np.frombuffer(data[data.index(b"data\n") + 5 :], dtype=np.uint8)
    assert runs.tolist() == [1, 255, 1, 255, 1, 255, 1, 235]
    assert read_binvox(path).count(Label.OCCUPIED) == 1000


def test_voxel_order_is_x_z_y(tmp_path):
    # One voxel at file index x * d * d + z * d + y with (x, y, z) = (1, 2, 3), d = 4.
    flat = np.zeros(64, dtype=np.uint8)
    flat[1 * 16 + 3 * 4 + 2] = 1
    starts = np.flatnonzero(np.diff(np.concatenate(([-1], flat))) != 0)
    lengths = np.diff(np.append(starts, 64))
    pairs = np.stack((flat[starts], lengths), axis=1).astype(np.uint8).tobytes()
    path = tmp_path / "one.binvox"
    path.write_bytes(b"#binvox 1\ndim 4 4 4\ntranslate 0 0 0\nscale 4\ndata\n" + pairs)
    assert read_binvox(path).cells_with(Label.OCCUPIED).tolist() == [[1, 2, 3]]


def test_resample_basics():
    fine = LabelGrid.empty(GridGeometry((0.0, 0.0, 0.0), 0.25, (8, 8, 8)))
    fine.labels[3, 3, 3] = Label.OCCUPIED
    fine.labels[4, 0, 0] = Label.ROI  # on the boundary x = 1.0: belongs to coarse cell 1 only
    coarse = resample(fine, 1.0)
    assert coarse.geometry.shape == (2, 2, 2)
    assert coarse.cells_with(Label.OCCUPIED).tolist() == [[0, 0, 0]]
    assert coarse.cells_with(Label.ROI).tolist() == [[1, 0, 0]]
    # Upsampling repeats cells; scale moves and stretches the grid.
    up = resample(coarse, 0.5, scale=2.0)
    assert up.geometry.shape == (8, 8, 8)
    assert up.count(Label.OCCUPIED) == 4**3 and up.count(Label.ROI) == 4**3
    # An off-grid origin is snapped outwards to a multiple of the resolution.
    shifted = LabelGrid.empty(GridGeometry((0.13, -0.07, 0.0), 0.1, (3, 3, 3)), fill=Label.OCCUPIED)
    out = resample(shifted, 0.1)
    assert out.geometry.origin == pytest.approx((0.1, -0.1, 0.0))
    assert out.geometry.shape == (4, 4, 3)
    assert out.count(Label.OCCUPIED) == 4 * 4 * 3  # overlap: every touched cell
    centres = resample(shifted, 0.1, samples=1)  # nearest neighbour: each centre lands in one cell
    assert centres.geometry.origin == pytest.approx((0.1, -0.1, 0.0))
    assert centres.geometry.shape == (3, 3, 3)
    assert centres.count(Label.OCCUPIED) == 3 * 3 * 3
    assert resample(coarse, 0.5, scale=2.0, samples=1).count(Label.ROI) == 4**3  # upsampling too
    with pytest.raises(ValueError, match="resolution"):
        resample(shifted, 0.0)


def test_large_grid_is_fast(tmp_path):
    rng = np.random.default_rng(0)
    labels = np.full((400, 400, 150), int(Label.FREE), dtype=np.uint8)
    labels[:, :, 0] = Label.OCCUPIED
    labels[rng.random(labels.shape) < 0.01] = Label.ROI
    grid = LabelGrid(torch.from_numpy(labels), GridGeometry((-2.0, -2.0, 0.0), 0.01, labels.shape))
    start = time.perf_counter()
    write_binvox(tmp_path / "big.binvox", grid)
    back = read_binvox(tmp_path / "big.binvox")
    assert time.perf_counter() - start < 15.0  # about 1 s; generous for loaded CI machines
    assert back.count(Label.OCCUPIED) == int((labels != Label.FREE).sum())


def test_missing_file_names_the_path(tmp_path):
    with pytest.raises(FileNotFoundError, match=re.escape(str(tmp_path / "nothing.binvox"))):
        read_binvox(tmp_path / "nothing.binvox")
    bad = tmp_path / "bad.binvox"
    bad.write_bytes(b"#binvox 1\ndim 4 4 5\ntranslate 0 0 0\nscale 1\ndata\n")
    with pytest.raises(FileFormatError, match="wrong dim"):
        read_binvox(bad)
