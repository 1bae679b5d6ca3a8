"""Mesh voxelization: exact cell counts on boxes, hole-free thin surfaces, part labels by name."""

from __future__ import annotations

import re

import numpy as np
import pytest
import trimesh
from scipy import ndimage

from vpp.world.io import FileFormatError, load_mesh, voxelize
from vpp.world.labels import Label

RES = 0.1


def offset_cube(side: float = 1.0, corner: float = 0.03) -> trimesh.Trimesh:
    """A cube whose faces lie inside cells (not on their boundaries), so the expected count is exact."""
    return trimesh.creation.box(extents=(side,) * 3).apply_translation((corner + side / 2,) * 3)


def wavy_sheet(n: int = 21, half: float = 0.2) -> trimesh.Trimesh:
    """An open, slanted, curved surface: a leaf blade without thickness."""
    xs = np.linspace(-half, half, n)
    x, y = np.meshgrid(xs, xs, indexing="ij")
    z = 0.03 * np.sin(7 * x) * np.cos(5 * y) + 0.3 * x + 0.1 * y
    vertices = np.stack((x.ravel(), y.ravel(), z.ravel()), axis=1)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = (i * n + j).ravel()
    faces = np.concatenate((np.stack((a, a + n, a + 1), 1), np.stack((a + 1, a + n, a + n + 1), 1)))
    return trimesh.Trimesh(vertices, faces)


@pytest.mark.parametrize("suffix", [".stl", ".ply", ".obj", ".off"])
def test_cube_file_gives_exact_counts(tmp_path, suffix):
    path = tmp_path / f"cube{suffix}"
    offset_cube().export(path)
    # Cube [0.03, 1.03]^3 at 0.1 m touches cells 0..10 on each axis: 11^3 solid, 11^3 - 9^3 shell.
    solid = load_mesh(path, RES, fill=True)
    assert solid.geometry.shape == (11, 11, 11)
    assert solid.count(Label.OCCUPIED) == 11**3
    shell = load_mesh(path, RES, label=Label.ROI)
    assert shell.count(Label.ROI) == 11**3 - 9**3
    assert shell.count(Label.FREE) == 9**3
    assert np.allclose(shell.geometry.origin, (0.0, 0.0, 0.0))


def test_scale_converts_file_units(tmp_path):
    path = tmp_path / "cube_cm.stl"
    offset_cube(side=100.0, corner=3.0).export(path)  # the same cube, in centimetres
    grid = load_mesh(path, RES, scale=0.01, fill=True)
    assert grid.geometry.shape == (11, 11, 11)
    assert grid.count(Label.OCCUPIED) == 11**3


def test_origin_snapped_to_resolution():
    box = trimesh.creation.box(extents=(0.2, 0.3, 0.1)).apply_translation((-1.234, 0.567, 0.891))
    grid = voxelize([(box, Label.OCCUPIED)], 0.01)
    ratio = np.asarray(grid.geometry.origin) / 0.01
    assert np.allclose(ratio, np.round(ratio), atol=1e-6)
    # The grid is tight: every face of its box holds a marked cell.
    occ = grid.labels.numpy() == Label.OCCUPIED
    for axis in range(3):
        assert occ.take(0, axis=axis).any() and occ.take(-1, axis=axis).any()


def test_filled_sphere_is_conservative():
    radius, centre, res = 0.05, np.array([0.0013, 0.0027, 0.0041]), 0.01
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=radius).apply_translation(centre)
    grid = voxelize([(sphere, Label.ROI)], res, fill=True)
    cells = np.argwhere(np.ones(grid.geometry.shape, dtype=bool))
    centres = np.asarray(grid.geometry.origin) + (cells + 0.5) * res
    dist = np.linalg.norm(centres - centre, axis=1)
    roi = grid.labels.numpy().reshape(-1) == Label.ROI
    assert roi[dist < radius * 0.98].all()  # inside (the icosphere is slightly inside the true sphere)
    assert not roi[dist > radius + res * np.sqrt(3) / 2].any()  # cells that cannot touch it


def test_thin_sheet_has_no_holes():
    res = 0.01
    grid = voxelize([(wavy_sheet(), Label.OCCUPIED)], res, bounds=((-0.2, -0.2, -0.3), (0.2, 0.2, 0.3)))
    free = grid.labels.numpy() == Label.FREE
    # A face-connected walk from below the sheet cannot reach above it: two free components.
    components, count = ndimage.label(free)
    assert count == 2
    assert components[:, :, 0].max() != components[:, :, -1].max()


def test_higher_label_wins_whatever_the_order():
    stem = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    fruit = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    for parts in ([(stem, Label.OCCUPIED), (fruit, Label.ROI)], [(fruit, Label.ROI), (stem, Label.OCCUPIED)]):
        grid = voxelize(parts, 0.01, fill=True)
        labels = grid.labels.numpy()
        centre = tuple(s // 2 for s in grid.geometry.shape)
        assert labels[centre] == Label.ROI
        assert labels[0, 0, 0] == Label.OCCUPIED


def test_fill_per_part_and_bounds():
    a = offset_cube(0.5, 0.03)
    b = offset_cube(0.5, 1.03)
    grid = voxelize([(a, Label.OCCUPIED), (b, Label.ROI)], RES, fill=[True, False])
    assert grid.count(Label.OCCUPIED) == 6**3
    assert grid.count(Label.ROI) == 6**3 - 4**3
    clipped = voxelize([(a, Label.OCCUPIED)], RES, fill=True, bounds=((0.0, 0.0, 0.0), (0.3, 0.3, 1.0)))
    assert clipped.geometry.shape == (3, 3, 10)
    assert clipped.count(Label.OCCUPIED) == 3 * 3 * 6
    with pytest.raises(ValueError, match="fill flags"):
        voxelize([(a, Label.OCCUPIED)], RES, fill=[True, False])
    with pytest.raises(ValueError, match="touch no cell"):
        voxelize([], RES)
    with pytest.raises(ValueError, match="scale"):
        voxelize([(offset_cube(1000.0), Label.OCCUPIED)], 0.001)


@pytest.mark.parametrize("suffix", [".glb", ".obj"])
def test_named_parts(tmp_path, suffix):
    leaf = trimesh.creation.box(extents=(0.3, 0.3, 0.004)).apply_translation((0.153, 0.153, 0.055))
    fruit = trimesh.creation.icosphere(radius=0.04).apply_translation((0.153, 0.153, 0.203))
    scene = trimesh.Scene()
    scene.add_geometry(leaf, node_name="leaf", geom_name="leaf")
    scene.add_geometry(fruit, node_name="fruit_1", geom_name="fruit_1")
    path = tmp_path / f"plant{suffix}"
    scene.export(path)

    grid = load_mesh(path, 0.01, part_labels={"fruit*": Label.ROI}, fill=True)
    labels = grid.labels.numpy()
    z = grid.geometry.origin[2] + (np.arange(grid.geometry.shape[2]) + 0.5) * 0.01
    occ_z = z[np.argwhere(labels == Label.OCCUPIED)[:, 2]]
    roi_z = z[np.argwhere(labels == Label.ROI)[:, 2]]
    assert np.all(np.abs(occ_z - 0.055) < 0.01)  # the leaf's layer only
    assert np.all(np.abs(roi_z - 0.203) < 0.04 + 0.01)  # the fruit only
    assert grid.count(Label.OCCUPIED) == 31 * 31  # [0.003, 0.303]^2 touches cells 0..30, one layer in z
    assert grid.count(Label.ROI) > 0.9 * 4 / 3 * np.pi * 4**3  # filled ball of radius 4 cells

    plain = load_mesh(path, 0.01)
    assert plain.count(Label.ROI) == 0


def test_missing_and_bad_mesh_files(tmp_path):
    with pytest.raises(FileNotFoundError, match=re.escape(str(tmp_path / "nope.obj"))):
        load_mesh(tmp_path / "nope.obj", 0.01)
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 99\nproperty float x\nend_header\n\x00")
    with pytest.raises(FileFormatError, match=re.escape(str(bad))):
        load_mesh(bad, 0.01)
