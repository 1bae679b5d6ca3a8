"""Procedural plants: presets, reproducibility, sizes, fruits and leaves."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vpp.scene import PRESETS, PlantParams, generate_plant, label_fruits
from vpp.world import Label

RES = 0.02  # coarse enough to be quick, fine enough for 4 cm fruits


@pytest.fixture(scope="module")
def plants() -> dict[tuple[str, int], object]:
    """A few plants per preset, generated once for the module."""
    return {(name, seed): generate_plant(PlantParams.preset(name), RES, seed) for name in PRESETS for seed in (0, 1, 2)}


def test_presets_are_the_reference_variants() -> None:
    assert set(PRESETS) == {"default", "more_leaves", "one_fruit", "no_fruit"}
    assert PlantParams.preset("one_fruit", seed=7).seed == 7


def test_bad_preset_names_itself_and_the_valid_ones() -> None:
    with pytest.raises(ValueError, match=r"'tomato'.*default.*more_leaves.*one_fruit.*no_fruit"):
        PlantParams.preset("tomato")


@pytest.mark.parametrize(
    "bad", [{"height": (0.9, 0.5)}, {"height": -1.0}, {"fruit_size": (float("nan"), 0.1)}, {"stem_radius": 0.0}]
)
def test_bad_params_raise_value_error_naming_the_field(bad: dict) -> None:
    with pytest.raises(ValueError, match=next(iter(bad)).split("_")[0]):
        PlantParams(**bad)


def test_same_seed_gives_identical_template() -> None:
    a = generate_plant(PlantParams(), RES, seed=11)
    b = generate_plant(PlantParams(), RES, seed=11)
    assert a.grid.geometry == b.grid.geometry
    assert torch.equal(a.grid.labels, b.grid.labels)
    assert torch.equal(a.fruit_index, b.fruit_index)
    assert a.fruits == b.fruits


def test_params_seed_is_the_default_seed() -> None:
    a = generate_plant(PlantParams(seed=5), RES)
    b = generate_plant(PlantParams(), RES, seed=5)
    assert torch.equal(a.grid.labels, b.grid.labels)


def test_different_seeds_give_different_plants(plants: dict) -> None:
    a, b = plants[("default", 0)], plants[("default", 1)]
    assert a.shape != b.shape or not torch.equal(a.grid.labels, b.grid.labels)


def test_height_within_the_requested_range(plants: dict) -> None:
    for (name, _), t in plants.items():
        lo, hi = PRESETS[name].height
        # The top cell holds the highest point: the grid height rounds up by less than a cell.
        assert lo - 1e-9 <= t.height <= hi + RES + 1e-9, (name, t.height)
    t = generate_plant(PlantParams(height=0.55), RES, seed=3)
    assert t.height == pytest.approx(0.55, abs=RES + 1e-9)


def test_plant_stands_on_the_ground_centred(plants: dict) -> None:
    for t in plants.values():
        assert t.box_min[2] == 0.0
        labels = t.grid.labels
        assert (labels[:, :, 0] != Label.FREE).any()  # the stem foot
        # The stem foot is at x = y = 0 of the template frame, within a stem's width.
        cells = torch.nonzero(labels != Label.FREE)
        foot = t.grid.geometry.cell_to_world(cells[cells[:, 2] == 0])
        assert foot[:, :2].abs().max() <= 0.02 + RES


def test_fruits_are_roi_inside_the_plant_and_pepper_sized(plants: dict) -> None:
    for (name, _), t in plants.items():
        lo, hi = PRESETS[name].num_fruits
        assert lo <= t.num_fruits <= hi
        assert sum(f.num_cells for f in t.fruits) == t.count(Label.ROI)
        for k, f in enumerate(t.fruits, start=1):
            cells = torch.nonzero(t.fruit_index == k)
            assert (t.grid.labels[cells[:, 0], cells[:, 1], cells[:, 2]] == Label.ROI).all()
            assert all(b0 >= p0 - 1e-9 for b0, p0 in zip(f.box_min, t.box_min, strict=True))
            assert all(b1 <= p1 + 1e-9 for b1, p1 in zip(f.box_max, t.box_max, strict=True))
            # A fruit of 4-10 cm covers its extent rounded out to whole cells.
            assert 0.04 - 1e-9 <= max(f.size) <= 0.10 + 2 * RES + 1e-9, f.size
            assert f.box_min[2] > 0.0  # hanging, not lying on the ground


def test_fruits_hang_below_the_top_of_the_plant(plants: dict) -> None:
    for t in plants.values():
        for f in t.fruits:
            assert f.box_max[2] < t.height - 0.05


def test_variants_fruit_counts(plants: dict) -> None:
    for seed in (0, 1, 2):
        assert plants[("no_fruit", seed)].count(Label.ROI) == 0
        assert plants[("no_fruit", seed)].num_fruits == 0
        one = plants[("one_fruit", seed)]
        assert one.num_fruits == 1
        assert int(label_fruits((one.grid.labels == Label.ROI).numpy()).max()) == 1


def test_more_leaves_has_more_foliage(plants: dict) -> None:
    for seed in (0, 1, 2):
        assert plants[("more_leaves", seed)].count(Label.OCCUPIED) > plants[("default", seed)].count(Label.OCCUPIED)


def test_leaves_are_thin_sheets() -> None:
    t = generate_plant(PlantParams.preset("no_fruit"), 0.01, seed=4)
    solid = (t.grid.labels == Label.OCCUPIED).numpy()
    # Vertical runs of occupied cells: leaves (near horizontal sheets) give runs of one or two
    # cells; only the stem and steep leaf parts give long runs.
    edges = np.diff(np.pad(solid, ((0, 0), (0, 0), (1, 1))).astype(np.int8), axis=2)
    runs = np.argwhere(edges == -1)[:, 2] - np.argwhere(edges == 1)[:, 2]
    assert len(runs) > 500
    assert np.median(runs) <= 2


def test_canopy_hides_fruits_from_above(plants: dict) -> None:
    """Looking straight down, some fruit columns are covered by leaves above the fruit."""
    covered = total = 0
    for (name, _), t in plants.items():
        if name == "no_fruit":
            continue
        labels = t.grid.labels
        for k in range(1, t.num_fruits + 1):
            cells = torch.nonzero(t.fruit_index == k)
            for x, y in torch.unique(cells[:, :2], dim=0).tolist():
                column = labels[x, y]
                top = int(torch.nonzero(column == Label.ROI).max())
                total += 1
                covered += bool((column[top + 1 :] == Label.OCCUPIED).any())
    assert total > 0
    assert covered / total > 0.3
