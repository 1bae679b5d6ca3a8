"""Plant templates: construction, fruit records, flips/swaps/yaw, and loaded plants.

Loading runs on files the tests write (binvox by the tests' own writer, ``.bt`` by OctoMap's
binvox2bt: tests/conftest.py); the tests named ``test_vg07_6_*`` and ``test_the_real_*``
check the reference plant VG07_6's own numbers and need its files (the ``vg07_6`` fixture).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import trimesh
import yaml
from scipy import ndimage

from vpp.scene import PlantParams, PlantTemplate, generate_plant, label_fruits
from vpp.scene.fruit_labels import fruit_stats
from vpp.scene.loaders import VG07_6_FRUIT_SCALE, load_plant, load_vg07_6, read_fruit_boxes
from vpp.world import GridGeometry, Label, LabelGrid
from vpp.world.io import voxelize, write_binvox

RES = 0.02


def _toy_labels() -> torch.Tensor:
    """A 1-cell stem with two separate 2x2x2 fruits, in a padded array."""
    labels = torch.full((9, 7, 8), int(Label.FREE), dtype=torch.uint8)
    labels[4, 3, 1:8] = Label.OCCUPIED
    labels[5:7, 3:5, 4:6] = Label.ROI
    labels[1:3, 1:3, 2:4] = Label.ROI
    return labels


@pytest.fixture(scope="module")
def plant() -> PlantTemplate:
    return generate_plant(PlantParams(), RES, seed=2)


def _assert_fruits_match_cells(t: PlantTemplate) -> None:
    """The template's fruit records are what its cells say (up to float rounding)."""
    recomputed = fruit_stats(t.fruit_index, t.grid.geometry)
    assert len(t.fruits) == len(recomputed)
    for f, g in zip(t.fruits, recomputed, strict=True):
        assert f.num_cells == g.num_cells
        for a, b in ((f.centre, g.centre), (f.box_min, g.box_min), (f.box_max, g.box_max)):
            assert a == pytest.approx(b, abs=1e-9)
    assert ((t.fruit_index > 0) == (t.grid.labels == Label.ROI)).all()


def test_from_labels_trims_centres_and_finds_fruits() -> None:
    t = PlantTemplate.from_labels("toy", _toy_labels(), resolution=0.1)
    assert t.shape == (6, 4, 7)  # trimmed to the plant: x 1..6, y 1..4, z 1..7
    assert t.box_min == pytest.approx((-0.3, -0.2, 0.0))
    assert t.height == pytest.approx(0.7)
    assert t.num_fruits == 2
    assert sorted(f.num_cells for f in t.fruits) == [8, 8]
    _assert_fruits_match_cells(t)


def test_from_labels_rejects_an_empty_grid() -> None:
    with pytest.raises(ValueError, match="no plant cell"):
        PlantTemplate.from_labels("empty", torch.ones((3, 3, 3), dtype=torch.uint8), 0.1)


def test_label_fruits_splits_touching_fruits_not_single_ones() -> None:
    spheres = [trimesh.creation.icosphere(3, radius=0.03).apply_translation((0, 0, z)) for z in (0.0, 0.06)]
    two = voxelize([(s, Label.ROI) for s in spheres], 0.01, fill=True)
    roi = (two.labels == Label.ROI).numpy()
    assert ndimage.label(roi, structure=np.ones((3, 3, 3)))[1] == 1  # they touch
    assert int(label_fruits(roi).max()) == 2
    one = voxelize([(trimesh.creation.icosphere(3, radius=0.04), Label.ROI)], 0.01, fill=True)
    assert int(label_fruits((one.labels == Label.ROI).numpy()).max()) == 1
    # Hollow shells (as in binvox fruit files) split just the same.
    shells = voxelize([(s, Label.ROI) for s in spheres], 0.01, fill=False)
    assert int(label_fruits((shells.labels == Label.ROI).numpy()).max()) == 2


def test_flips_and_swap_are_exact_mirrors(plant: PlantTemplate) -> None:
    for t in (plant.flipped(x=True), plant.flipped(y=True), plant.flipped(x=True, y=True), plant.swapped()):
        assert t.count(Label.OCCUPIED) == plant.count(Label.OCCUPIED)
        assert t.count(Label.ROI) == plant.count(Label.ROI)
        assert t.num_fruits == plant.num_fruits
        _assert_fruits_match_cells(t)
    fx = plant.flipped(x=True)
    assert fx.box_min[0] == pytest.approx(-plant.box_max[0])
    assert torch.equal(fx.flipped(x=True).grid.labels, plant.grid.labels)
    sw = plant.swapped()
    assert sw.shape == (plant.shape[1], plant.shape[0], plant.shape[2])
    assert torch.equal(sw.grid.labels, plant.grid.labels.permute(1, 0, 2))


def test_quarter_turn_yaw_is_exact(plant: PlantTemplate) -> None:
    quarter = plant.yawed(math.pi / 2)
    assert quarter.count(Label.OCCUPIED) == plant.count(Label.OCCUPIED)
    # Rotating +90 deg maps (x, y) to (-y, x): the box corners follow.
    assert quarter.box_min[0] == pytest.approx(-plant.box_max[1])
    assert quarter.box_min[1] == pytest.approx(plant.box_min[0])
    back = quarter.yawed(-math.pi / 2)
    assert torch.equal(back.grid.labels, plant.grid.labels)


def test_yaw_keeps_fruits_and_ground(plant: PlantTemplate) -> None:
    for angle in (0.3, 1.0, 2.5, -0.7):
        t = plant.yawed(angle)
        assert t.num_fruits == plant.num_fruits
        assert t.shape[2] == plant.shape[2] and t.box_min[2] == 0.0
        _assert_fruits_match_cells(t)
        # Re-quantizing may thicken but never loses solid cells' worth of plant.
        assert t.count(Label.OCCUPIED) >= 0.9 * plant.count(Label.OCCUPIED)
        centre = np.mean([f.centre for f in t.fruits], axis=0)
        c, s = math.cos(angle), math.sin(angle)
        expected = np.mean(
            [(c * f.centre[0] - s * f.centre[1], s * f.centre[0] + c * f.centre[1]) for f in plant.fruits], 0
        )
        assert centre[:2] == pytest.approx(expected, abs=RES)


@pytest.mark.parametrize("angle", [0.1, 0.4, math.pi / 4, 1.2, 2.0, 3.0])
def test_yaw_keeps_thin_surfaces_closed(angle: float) -> None:
    """A hollow one-cell-thick shell still encloses its inside after rotation: no leaks."""
    shell = trimesh.creation.box(extents=(0.2, 0.14, 0.1)).apply_translation((0.003, 0.001, 0.06))
    grid = voxelize([(shell, Label.OCCUPIED)], 0.01, fill=False)
    t = PlantTemplate.from_labels("shell", grid.labels, 0.01)

    def enclosed_regions(template: PlantTemplate) -> int:
        free = np.pad(template.grid.labels.numpy(), 1, constant_values=int(Label.FREE)) == Label.FREE
        return ndimage.label(free)[1]  # face-connected: the walk a ray of cells could take

    assert enclosed_regions(t) == 2
    assert enclosed_regions(t.yawed(angle)) >= 2


def test_load_plant_binvox_with_scale_and_fruit_file(tmp_path) -> None:
    labels = _toy_labels()
    plant_only = torch.where(labels == Label.ROI, int(Label.FREE), labels).to(torch.uint8)
    # Plant in "decimetres" (10 cm voxels), fruits in the same frame and units.
    geometry = GridGeometry((-0.4, -0.3, 0.0), 1.0, labels.shape)
    write_binvox(tmp_path / "p.binvox", LabelGrid(plant_only, geometry))
    write_binvox(tmp_path / "f.binvox", LabelGrid(labels, geometry), labels=(Label.ROI,))
    t = load_plant(tmp_path / "p.binvox", tmp_path / "f.binvox", scale=0.1, resolution=0.1, samples=1)
    assert t.shape == (6, 4, 7)
    assert t.count(Label.ROI) == 16 and t.num_fruits == 2
    assert t.name == "p"
    assert t.box_min[2] == 0.0


def test_load_plant_mesh_to_target_height(tmp_path) -> None:
    # In centimetres, off the lattice (a mesh keeps its placement: its box may take one more cell).
    stem = trimesh.creation.box(extents=(2.0, 2.0, 60.0)).apply_translation((10.3, 5.3, 30.3))
    fruit = trimesh.creation.icosphere(2, radius=3.0).apply_translation((15.3, 5.3, 40.3))
    scene = trimesh.Scene()
    scene.add_geometry(stem, geom_name="stem")
    scene.add_geometry(fruit, geom_name="fruit_1")
    path = tmp_path / "plant.glb"
    scene.export(path)
    t = load_plant(path, target_height=0.6, resolution=0.02, part_labels={"fruit": Label.ROI}, fill=True)
    assert 0.6 - 1e-9 <= t.height <= 0.6 + 2 * 0.02 + 1e-9
    assert t.num_fruits == 1
    assert max(t.fruits[0].size) == pytest.approx(0.06, abs=0.04)
    assert abs(t.box_min[0] + t.box_max[0]) <= 0.02 + 1e-9  # centred in x


def test_load_plant_rejects_scale_and_height_together(tmp_path) -> None:
    with pytest.raises(ValueError, match="target_height or scale"):
        load_plant(tmp_path / "p.binvox", target_height=0.8, scale=0.01)


def test_load_plant_in_inches_with_fruits_in_metres(tmp_path, write_binvox_file, fruit_files) -> None:
    """VG07_6's arrangement, on made files: the plant binvox in inches, its fruit binvox and
    fruit boxes in metres about the same origin; fruit_scale aligns them, and the template's
    source_frame maps the boxes onto its fruits."""
    inch, step = 0.0254, 0.5  # the plant file: half-inch voxels
    translate = np.array([-12.0, -12.0, 0.0])  # inches
    plant = np.zeros((48, 48, 48), dtype=bool)
    plant[23:25, 23:25, :40] = True  # a stem of 40 voxels: 20 in = 0.508 m
    # The plant model holds its fruits, as VG07_6's does: each fruit's ball, filled (a little
    # larger than the fruit file's shell, so the aligned shell lies wholly on plant cells).
    i, j, k = np.indices(plant.shape)
    for c, r in zip(fruit_files.centres, fruit_files.radii, strict=True):
        centre = np.asarray(fruit_files.origin) + (np.asarray(c) + 0.5) * fruit_files.resolution  # metres
        v = (centre / inch - translate) / step - 0.5  # plant voxels
        radius = (r + 1.5) * fruit_files.resolution / inch / step
        plant |= (i - v[0]) ** 2 + (j - v[1]) ** 2 + (k - v[2]) ** 2 <= radius**2
    write_binvox_file(tmp_path / "plant.binvox", plant, translate, 48 * step)
    boxes = [{"min": list(lo), "max": list(hi)} for lo, hi in fruit_files.boxes]
    (tmp_path / "rois.yaml").write_text(yaml.safe_dump(boxes))

    # A few per cent taller than the file's own scale, as VG07_6 is loaded (0.85 m, 0.824 m in inches).
    t = load_plant(tmp_path / "plant.binvox", fruit_files.binvox, target_height=0.52, fruit_scale=1 / inch)
    assert t.height == pytest.approx(0.52, abs=0.01)
    assert t.num_fruits == fruit_files.num_fruits
    # Aligned, the fruits lie on the plant's own fruit cells: loaded alone, the plant has the
    # same box (so the same frame), and each ROI cell of t is occupied there. (With 1 / 0.03 for
    # fruit_scale, 42 % would be.)
    alone = load_plant(tmp_path / "plant.binvox", target_height=0.52)
    assert alone.shape == t.shape and alone.box_min == pytest.approx(t.box_min)
    roi = t.grid.labels == Label.ROI
    assert bool((alone.grid.labels[roi] == Label.OCCUPIED).all())
    matched = set()
    for lo, hi in read_fruit_boxes(tmp_path / "rois.yaml"):
        tlo, thi = (np.array(p) for p in t.source_frame.fruit_to_template([lo, hi]))
        k = int(np.argmin([np.linalg.norm(np.array(f.centre) - (tlo + thi) / 2) for f in t.fruits]))
        matched.add(k)
        assert np.abs(np.array(t.fruits[k].box_min) - tlo).max() <= 0.015  # resampled: a cell of slack
        assert np.abs(np.array(t.fruits[k].box_max) - thi).max() <= 0.015
    assert len(matched) == fruit_files.num_fruits  # one fruit per box


def test_read_fruit_boxes_rejects_malformed_yaml(tmp_path) -> None:
    bad = tmp_path / "rois.yaml"
    bad.write_text("- {min: [0, 0], max: [1, 1, 1]}\n")
    with pytest.raises(ValueError, match=r"rois\.yaml"):
        read_fruit_boxes(bad)


# -- the reference plant ----------------------------------------------------------------

# The reference's numbers for VG07_6 at 1 cm and 0.85 m (docs/paper.md, section "The reference
# implementation"; the files from github.com/zengxyu/vpp-learning): a 48 x 63 x 85 grid,
# about 11,300 occupied and 1,970 ROI cells, 7 fruits. The reference voxelized the meshes its
# own way; resampling the binvox files lands within a few per cent: tolerances below.
SHAPE_TOL = 1  # cells per axis
COUNT_TOL = 0.10  # relative, occupied and ROI counts
BOX_TOL = 0.02  # metres, each face of a fruit box against the yaml's


@pytest.fixture(scope="module")
def vg07_6_template(vg07_6) -> PlantTemplate:
    return load_vg07_6(vg07_6, resolution=0.01, target_height=0.85)


def test_vg07_6_matches_the_reference_numbers(vg07_6_template: PlantTemplate) -> None:
    t = vg07_6_template
    assert all(abs(a - b) <= SHAPE_TOL for a, b in zip(t.shape, (48, 63, 85), strict=True)), t.shape
    assert t.count(Label.OCCUPIED) == pytest.approx(11_300, rel=COUNT_TOL)
    assert t.count(Label.ROI) == pytest.approx(1_970, rel=COUNT_TOL)
    assert t.num_fruits == 7
    assert t.height == pytest.approx(0.85, abs=0.01)


def test_vg07_6_fruits_match_the_yaml_boxes(vg07_6, vg07_6_template: PlantTemplate) -> None:
    """The fruit binvox is in metres, the plant's in inches, about one origin (fruit_scale)."""
    t = vg07_6_template
    boxes = read_fruit_boxes(vg07_6 / "VG07_6_rois.yaml")
    assert len(boxes) == 7
    matched = set()
    for lo, hi in boxes:
        tlo, thi = (np.array(p) for p in t.source_frame.fruit_to_template([lo, hi]))
        centre = (tlo + thi) / 2
        k = int(np.argmin([np.linalg.norm(np.array(f.centre) - centre) for f in t.fruits]))
        matched.add(k)
        f = t.fruits[k]
        assert np.abs(np.array(f.box_min) - tlo).max() <= BOX_TOL
        assert np.abs(np.array(f.box_max) - thi).max() <= BOX_TOL
    assert len(matched) == 7  # one fruit per box


def test_vg07_6_alignment_constant_is_inches(vg07_6) -> None:
    assert pytest.approx(1 / 0.0254) == VG07_6_FRUIT_SCALE
    # At the files' own scale (inches to metres) the plant is about 0.82 m tall.
    t = load_plant(vg07_6 / "VG07_6.binvox", scale=0.0254, resolution=0.02)
    assert t.height == pytest.approx(0.824, abs=0.02)


def test_plant_from_grids_merges_octomap_files_roi_over_occupied(tmp_path):
    from vpp.scene import plant_from_grids
    from vpp.world.io import read_bt, write_bt

    res = 0.05
    plant = LabelGrid.empty(GridGeometry((0.0, 0.0, 0.0), res, (4, 4, 6)), fill=Label.UNKNOWN)
    plant.labels[1:3, 1:3, :] = int(Label.OCCUPIED)  # a stem
    plant.labels[0, 0, 0] = int(Label.FREE)
    fruit = LabelGrid.empty(GridGeometry((0.05, 0.05, 0.2), res, (2, 2, 2)), fill=Label.FREE)
    fruit.labels[:] = int(Label.OCCUPIED)  # a .bt file knows only occupied: read back as ROI
    write_bt(tmp_path / "plant.bt", plant)
    write_bt(tmp_path / "fruits.bt", fruit)
    template = plant_from_grids(
        "stem", [read_bt(tmp_path / "plant.bt"), read_bt(tmp_path / "fruits.bt", occupied_label=Label.ROI)]
    )
    assert template.count(Label.ROI) == 8  # the fruit cells, over the stem's
    assert template.count(Label.OCCUPIED) == 4 * 6 - 8
    assert template.count(Label.UNKNOWN) == 0  # unknown became free
    assert template.num_fruits == 1 and template.fruits[0].num_cells == 8


def test_plant_from_grids_names_the_grid_that_does_not_fit():
    from vpp.scene import plant_from_grids

    a = LabelGrid.empty(GridGeometry((0.0, 0.0, 0.0), 0.05, (2, 2, 2)), fill=Label.OCCUPIED)
    b = LabelGrid.empty(GridGeometry((0.0, 0.0, 0.0), 0.02, (2, 2, 2)), fill=Label.OCCUPIED)
    c = LabelGrid.empty(GridGeometry((0.01, 0.0, 0.0), 0.05, (2, 2, 2)), fill=Label.OCCUPIED)
    with pytest.raises(ValueError, match=r"grid 1 has resolution 0\.02"):
        plant_from_grids("x", [a, b])
    with pytest.raises(ValueError, match="grid 1's origin"):
        plant_from_grids("x", [a, c])
    with pytest.raises(ValueError, match="no grid"):
        plant_from_grids("x", [])


def test_octomap_files_of_a_plant_and_its_fruits_become_a_template(
    tmp_path, write_binvox_file, octomap_bt, fruit_files, fruit_bt
):
    from vpp.scene import plant_from_grids
    from vpp.world.io import read_bt

    # A stem on the fruit file's lattice (1 cm), through the first fruit; OctoMap makes its map.
    stem = np.zeros_like(fruit_files.occupied)
    x, y, _ = fruit_files.centres[0]
    stem[x, y, :] = True
    binvox = write_binvox_file(tmp_path / "stem.binvox", stem, fruit_files.origin, 0.32)
    plant = read_bt(octomap_bt(binvox, tmp_path / "stem.bt"))
    fruits = read_bt(fruit_bt, occupied_label=Label.ROI)
    template = plant_from_grids("made", [plant, fruits])
    assert template.count(Label.ROI) == fruits.count(Label.ROI) == int(fruit_files.occupied.sum())
    assert template.count(Label.OCCUPIED) == int((stem & ~fruit_files.occupied).sum())  # ROI over the stem
    assert template.count(Label.UNKNOWN) == 0
    assert template.num_fruits == fruit_files.num_fruits


def test_the_real_octomap_fruits_become_the_plants_roi(vg07_6):
    from vpp.scene import plant_from_grids
    from vpp.world.io import read_bt

    fruits = read_bt(vg07_6 / "VG07_6_fruits_0.01.bt", occupied_label=Label.ROI)
    template = plant_from_grids("VG07_6 fruits", [fruits])
    assert template.count(Label.ROI) == fruits.count(Label.ROI) > 0
    assert template.num_fruits == 7  # the plant's seven fruits
