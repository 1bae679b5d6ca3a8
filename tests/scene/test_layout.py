"""Scene layout: reproducibility, spacing, margins, boxes, fruits, impossible configs."""

from __future__ import annotations

import math

import pytest
import torch

from vpp.scene import PlantParams, PlantTemplate, Scene, SceneConfig, generate_plant, make_scene
from vpp.scene.layout import layout_boxes
from vpp.world import Label

RES = 0.05  # coarse: 80 x 80 x 30 cells for the default 4 x 4 x 1.5 m world


def _config(**overrides) -> SceneConfig:
    return SceneConfig(resolution=RES, **overrides)


def _footprint_gap(a, b) -> float:
    """Distance between two plants' boxes in x/y (0 when they touch or overlap)."""
    gx = max(0.0, max(a.box_min[0] - b.box_max[0], b.box_min[0] - a.box_max[0]))
    gy = max(0.0, max(a.box_min[1] - b.box_max[1], b.box_min[1] - a.box_max[1]))
    return math.hypot(gx, gy)


def _check_scene(scene: Scene, config: SceneConfig) -> None:
    """Everything a scene promises, checked against its ground-truth cells."""
    gt = scene.ground_truth
    res = gt.geometry.resolution
    assert gt.geometry.origin == (0.0, 0.0, 0.0)
    assert gt.geometry.size == pytest.approx(config.world_size)
    assert len(scene.plants) == config.num_plants
    inside_some_box = torch.zeros(gt.geometry.shape, dtype=torch.bool)
    for i, p in enumerate(scene.plants):
        lo = [round(v / res) for v in p.box_min]
        hi = [round(v / res) for v in p.box_max]
        window = tuple(slice(a, b) for a, b in zip(lo, hi, strict=True))
        block = gt.labels[window]
        inside_some_box[window] = True
        # Plants stand on the ground, and the box is tight around the plant's cells.
        assert p.box_min[2] == 0.0 and (block[:, :, 0] != Label.FREE).any()
        for axis in range(3):
            solid = (block != Label.FREE).any(dim=tuple(d for d in range(3) if d != axis))
            assert solid[0] and solid[-1], (i, axis)
        # Wall margin.
        assert min(p.box_min[:2]) >= config.wall_margin - 1e-9
        assert p.box_max[0] <= config.world_size[0] - config.wall_margin + 1e-9
        assert p.box_max[1] <= config.world_size[1] - config.wall_margin + 1e-9
        assert p.box_max[2] <= config.world_size[2] + 1e-9
        for q in scene.plants[:i]:
            if config.placement == "fixed":  # at their positions: boxes apart
                overlap = [p.box_min[k] < q.box_max[k] and q.box_min[k] < p.box_max[k] for k in (0, 1)]
                assert not all(overlap)
            elif config.placement == "spaced":
                assert _footprint_gap(p, q) >= config.min_spacing - 1e-9
            else:  # the reference's rule: lower corners apart, boxes may overlap
                corners = math.hypot(p.box_min[0] - q.box_min[0], p.box_min[1] - q.box_min[1])
                assert corners >= config.min_spacing - 1e-9
    # The collision boxes hold every non-free cell.
    assert ((gt.labels != Label.FREE) <= inside_some_box).all()
    assert not (gt.labels == Label.UNKNOWN).any()
    # The fruit list accounts for every ROI cell, each fruit inside its plant's box.
    assert sum(f.num_cells for f in scene.fruits) == gt.count(Label.ROI)
    for f in scene.fruits:
        p = scene.plants[f.plant]
        lo = [round(v / res) for v in f.box_min]
        hi = [round(v / res) for v in f.box_max]
        assert all(a >= b - 1e-9 for a, b in zip(f.box_min, p.box_min, strict=True))
        assert all(a <= b + 1e-9 for a, b in zip(f.box_max, p.box_max, strict=True))
        roi_in_box = int((gt.labels[tuple(slice(a, b) for a, b in zip(lo, hi, strict=True))] == Label.ROI).sum())
        assert roi_in_box >= f.num_cells
        centre_cell = gt.geometry.world_to_cell(torch.tensor(f.centre))
        assert gt.geometry.contains_cell(centre_cell)


def test_default_config_is_the_reference_world() -> None:
    c = SceneConfig()
    assert c.world_size == (4.0, 4.0, 1.5) and c.resolution == 0.01 and c.num_plants == 4
    assert c.min_spacing == 0.5 and c.wall_margin == 0.3
    assert c.random_flip and c.random_swap and not c.random_yaw


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_scene_keeps_its_promises(seed: int) -> None:
    config = _config()
    _check_scene(make_scene(config, seed), config)


@pytest.mark.parametrize("num_plants", [1, 2, 6, 8])
def test_scene_sizes_of_the_paper_study(num_plants: int) -> None:
    config = _config(num_plants=num_plants)
    _check_scene(make_scene(config, seed=3), config)


def test_same_seed_same_scene_different_seed_different_scene() -> None:
    config = _config()
    a, b, c = make_scene(config, 7), make_scene(config, 7), make_scene(config, 8)
    assert torch.equal(a.ground_truth.labels, b.ground_truth.labels)
    assert a.plants == b.plants and a.fruits == b.fruits and a.seed == 7
    assert not torch.equal(a.ground_truth.labels, c.ground_truth.labels)


def test_flips_and_swaps_are_drawn_and_applied() -> None:
    config = _config(num_plants=8)
    plants = [p for seed in range(3) for p in make_scene(config, seed).plants]
    assert any(p.flip_x for p in plants) and any(not p.flip_x for p in plants)
    assert any(p.swap_xy for p in plants) and any(p.flip_y for p in plants)
    fixed = [p for p in make_scene(_config(random_flip=False, random_swap=False), 0).plants]
    assert not any(p.flip_x or p.flip_y or p.swap_xy for p in fixed)


def test_random_yaw_scene() -> None:
    config = _config(random_yaw=True)
    scene = make_scene(config, seed=4)
    assert all(0.0 <= p.yaw < 2 * math.pi for p in scene.plants) and any(p.yaw for p in scene.plants)
    _check_scene(scene, config)


def test_templates_and_weights() -> None:
    a = generate_plant(PlantParams.preset("no_fruit"), RES, seed=1)
    b = generate_plant(PlantParams.preset("one_fruit"), RES, seed=1)
    only_b = make_scene(_config(plants=(a, b), plant_weights=(0.0, 1.0)), seed=0)
    assert {p.name for p in only_b.plants} == {b.name}
    assert len(only_b.fruits) == 4
    both = make_scene(_config(num_plants=8), seed=0, templates=[a, b])
    assert {p.name for p in both.plants} == {a.name, b.name}
    mixed = make_scene(_config(plants=("no_fruit", PlantParams.preset("one_fruit")), num_plants=8), seed=1)
    assert {p.name.split("#")[0] for p in mixed.plants} == {"no_fruit", "one_fruit"}
    _check_scene(mixed, _config(num_plants=8))


def test_positions_place_the_template_frame() -> None:
    scene = make_scene(_config(), seed=5)
    for p in scene.plants:
        t = p.template
        assert p.box_min == pytest.approx(tuple(a + b for a, b in zip(t.box_min, p.position, strict=True)))
        assert p.position[2] == 0.0


def test_impossible_configs_raise_naming_the_values() -> None:
    with pytest.raises(ValueError, match=r"num_plants=8.*min_spacing=1\.5"):
        make_scene(_config(num_plants=8, min_spacing=1.5), seed=0)
    # Passes the area bound but jams every time: bounded attempts, then the error.
    with pytest.raises(ValueError, match=r"max_attempts=5"):
        make_scene(_config(num_plants=8, min_spacing=1.0, max_attempts=5), seed=0)
    with pytest.raises(ValueError, match="does not fit"):
        make_scene(_config(world_size=(1.0, 1.0, 1.5), num_plants=1), seed=0)
    with pytest.raises(ValueError, match="does not fit"):
        make_scene(_config(world_size=(4.0, 4.0, 0.4)), seed=0)


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"num_plants": 0}, "num_plants"),
        ({"world_size": (4.0, -1.0, 1.5)}, "world_size"),
        ({"resolution": 0.0}, "resolution"),
        ({"min_spacing": -0.1}, "min_spacing"),
        ({"plants": ()}, "plants"),
        ({"plant_weights": (1.0, 2.0)}, "plant_weights"),
    ],
)
def test_bad_configs_raise_naming_the_field(overrides: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        SceneConfig(**overrides)


def test_unknown_preset_and_resolution_mismatch_raise() -> None:
    with pytest.raises(ValueError, match="tomato"):
        _config(plants=("tomato",))
    coarse = generate_plant(PlantParams(), 0.1, seed=0)
    with pytest.raises(ValueError, match="resolution"):
        make_scene(_config(), seed=0, templates=[coarse])


def test_default_scene_at_one_centimetre() -> None:
    """The reference world: 400 x 400 x 150 cells, four plants."""
    config = SceneConfig()
    scene = make_scene(config, seed=0)
    assert scene.ground_truth.geometry.shape == (400, 400, 150)
    _check_scene(scene, config)


def test_vg07_6_scene(vg07_6) -> None:
    from vpp.scene.loaders import load_vg07_6

    plant = load_vg07_6(vg07_6, resolution=RES)
    config = _config(num_plants=4)
    scene = make_scene(config, seed=2, templates=[plant])
    assert len(scene.fruits) == 4 * plant.num_fruits
    _check_scene(scene, config)


# -- the reference's placement rule ---------------------------------------------------------


def _box_template(cells: tuple[int, int, int], resolution: float = 0.01) -> PlantTemplate:
    """A stand-in plant: only its box matters to placement (two solid corners span it)."""
    labels = torch.full(cells, int(Label.FREE), dtype=torch.uint8)
    labels[0, 0, 0] = labels[-1, -1, -1] = int(Label.OCCUPIED)
    return PlantTemplate.from_labels("box", labels, resolution)


def _closest_gaps(boxes: torch.Tensor) -> tuple[bool, float]:
    """Whether two of the boxes ``(P, 2, 3)`` overlap in x/y, and the least footprint gap (0: overlap)."""
    lo, hi = boxes[:, 0, :2], boxes[:, 1, :2]
    i, j = torch.triu_indices(len(boxes), len(boxes), 1)
    separation = torch.maximum(lo[i] - hi[j], lo[j] - hi[i])  # per pair and axis; negative: overlapping
    overlap = (separation < 0).all(dim=-1)
    return bool(overlap.any()), float(separation.clamp(min=0).norm(dim=-1).min())


@pytest.fixture
def one_thread():
    """Layouts are many tiny tensor operations: a second thread only adds contention."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_reference_placement_matches_the_references_numbers(one_thread) -> None:
    """The reference's rule over 1,000 scenes gives its layouts' statistics.

    The reference's numbers (a simulation of its placement code, ``random_plant_position_
    helper.py``, with VG07_6's 48 x 62 cell box): 22 % of scenes have overlapping boxes,
    90 % a pair closer than 0.5 m, and the median closest gap is 14 cm. Tolerances: 0.05
    on the shares (over 1,000 scenes a share's standard error is 0.013), 3 cm on the
    median (its spread over 1,000 scenes is about 1 cm). Over 10,000 seeds vpp gives
    23.3 %, 90.5 % and 13 cm.
    """
    config = SceneConfig(plants=(_box_template((48, 62, 2)),), placement="reference", plant_draw="cycle")
    stats = [_closest_gaps(layout_boxes(config, seed)) for seed in range(1000)]
    overlapping = sum(o for o, _ in stats) / len(stats)
    gaps = torch.tensor([g for _, g in stats])
    assert overlapping == pytest.approx(0.22, abs=0.05)
    assert float((gaps < 0.5).float().mean()) == pytest.approx(0.90, abs=0.05)
    assert float(gaps.median()) == pytest.approx(0.14, abs=0.03)
    # The default keeps every footprint 0.5 m from every other.
    spaced = SceneConfig(plants=config.plants)
    assert min(_closest_gaps(layout_boxes(spaced, seed))[1] for seed in range(50)) >= 0.5 - 1e-9


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_reference_placement_keeps_its_promises_and_merges_overlaps(seed: int) -> None:
    # A small world, so boxes often overlap.
    config = _config(world_size=(2.4, 2.4, 1.5), placement="reference")
    scene = make_scene(config, seed)
    _check_scene(scene, config)
    assert torch.equal(scene.collision_boxes, layout_boxes(config, seed))


def test_overlapping_plants_keep_both_plants_cells() -> None:
    config = _config(world_size=(2.4, 2.4, 1.5), placement="reference")
    overlapping = [s for s in range(8) if _closest_gaps(layout_boxes(config, s))[0]]
    assert overlapping, "no overlapping layout among the seeds"
    scene = make_scene(config, overlapping[0])
    # Every plant's solid cells are solid in the world, ROI cells ROI: nothing is erased.
    res = RES
    for p in scene.plants:
        lo = [round(v / res) for v in p.box_min]
        window = tuple(slice(a, a + n) for a, n in zip(lo, p.template.shape, strict=True))
        world, own = scene.ground_truth.labels[window], p.template.grid.labels
        assert (world >= own).all()
    _check_scene(scene, config)


def test_cycle_draws_the_sources_in_turn() -> None:
    a = generate_plant(PlantParams.preset("no_fruit"), RES, seed=1)
    b = generate_plant(PlantParams.preset("one_fruit"), RES, seed=1)
    scene = make_scene(_config(plants=(a, b), num_plants=4, plant_draw="cycle"), seed=3)
    assert sorted(p.name for p in scene.plants) == sorted([a.name, b.name] * 2)  # placed largest first
    reference = _config(plants=(a, b), num_plants=4, plant_draw="cycle", placement="reference")
    assert [p.name for p in make_scene(reference, seed=3).plants] == [a.name, b.name, a.name, b.name]


def test_bad_placement_or_draw_raise() -> None:
    with pytest.raises(ValueError, match="placement"):
        SceneConfig(placement="grid")
    with pytest.raises(ValueError, match="plant_draw"):
        SceneConfig(plant_draw="each")


#: The arm experiment's plant centres around its pole at (1.2, 1.2) (conf/scene/arm.yaml).
ARM_POSITIONS = ((1.8, 1.8), (0.6, 0.6), (1.8, 0.6), (0.6, 1.8))


@pytest.mark.parametrize("seed", [0, 5])
def test_fixed_placement_centres_each_drawn_plant_on_its_position(seed: int) -> None:
    config = _config(world_size=(2.4, 2.4, 1.4), placement="fixed", positions=ARM_POSITIONS, wall_margin=0.0)
    scene = make_scene(config, seed)
    _check_scene(scene, config)
    for plant, (x, y) in zip(scene.plants, ARM_POSITIONS, strict=True):
        centre = [(lo + hi) / 2 for lo, hi in zip(plant.box_min[:2], plant.box_max[:2], strict=True)]
        assert centre == pytest.approx([x, y], abs=RES / 2 + 1e-9)
    assert torch.equal(layout_boxes(config, seed), scene.collision_boxes)
    # other plants on other seeds, at the same places
    assert not torch.equal(make_scene(config, seed + 1).ground_truth.labels, scene.ground_truth.labels)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"placement": "fixed"}, "positions goes with placement='fixed'"),
        ({"positions": ARM_POSITIONS}, "positions goes with placement='fixed'"),
        ({"placement": "fixed", "positions": ARM_POSITIONS[:3]}, "one \\(x, y\\) per plant: num_plants=4, got 3"),
    ],
    ids=["no positions", "positions without fixed", "too few"],
)
def test_bad_fixed_placements_raise_naming_the_values(overrides: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        _config(world_size=(2.4, 2.4, 1.4), **overrides)


def test_fixed_plants_that_leave_the_world_or_overlap_raise_naming_the_plant() -> None:
    outside = _config(world_size=(2.4, 2.4, 1.4), num_plants=1, placement="fixed", positions=[(2.35, 1.2)])
    with pytest.raises(ValueError, match=r"plant 0 at \(2\.35, 1\.2\) m does not fit in the world"):
        make_scene(outside, 0)
    overlap = _config(world_size=(2.4, 2.4, 1.4), num_plants=2, placement="fixed", positions=[(1.2, 1.2), (1.3, 1.2)])
    with pytest.raises(ValueError, match=r"plant 1 at \(1\.3, 1\.2\) m overlaps another plant's box"):
        make_scene(overlap, 0)


def test_a_cell_fruit_in_two_plants_counts_once_for_the_later() -> None:
    # Two 10 x 10 cell plants in a 14 x 14 cell world: every layout overlaps.
    labels = torch.full((10, 10, 4), int(Label.OCCUPIED), dtype=torch.uint8)
    labels[2:8, 2:8, 0:2] = int(Label.ROI)  # one fruit of 72 cells
    plant = PlantTemplate.from_labels("cube", labels, RES)
    config = SceneConfig(
        world_size=(0.7, 0.7, 0.3),
        resolution=RES,
        num_plants=2,
        wall_margin=0.0,
        plants=(plant,),
        placement="reference",
    )
    scene = make_scene(config, seed=1)
    cells = {f.plant: f.num_cells for f in scene.fruits}
    assert cells[1] == 72 and 0 < cells[0] < 72  # the later plant keeps its whole fruit
    assert sum(cells.values()) == scene.ground_truth.count(Label.ROI)
