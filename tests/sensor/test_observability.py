"""Observable cells: occlusion by the plant itself and by other plants, range, caching."""

from __future__ import annotations

import torch

from vpp.scene import SceneConfig, make_scene
from vpp.sensor.observability import ObservabilityConfig, observable_cells, observable_mask, viewpoints
from vpp.world import GridGeometry, Label

GEO = GridGeometry((0.0, 0.0, 0.0), 0.1, (20, 20, 10))


def free_world() -> torch.Tensor:
    return torch.full(GEO.shape, int(Label.FREE), dtype=torch.uint8)


def test_cube_on_the_floor_shows_its_faces_but_not_its_core_or_bottom():
    labels = free_world()
    labels[9:12, 9:12, 0:3] = Label.ROI
    points = viewpoints(
        GEO, torch.tensor([[[0.9, 0.9, 0.0], [1.2, 1.2, 0.3]]], dtype=torch.float64), ObservabilityConfig(spacing=0.3)
    )
    mask = observable_mask(labels, GEO, points)
    assert mask[10, 10, 2] and mask[9, 10, 1] and mask[11, 11, 2]  # top, side, corner
    assert not mask[10, 10, 1]  # the core
    assert not mask[10, 10, 0]  # bottom centre, against the floor
    assert not (mask & (labels != Label.ROI)).any()


def test_a_fruit_inside_a_closed_shell_is_not_observable():
    labels = free_world()
    labels[5:10, 5:10, 2:7] = Label.OCCUPIED
    labels[6:9, 6:9, 3:6] = Label.FREE  # hollow
    labels[7, 7, 4] = Label.ROI  # a fruit floating inside, free all around it
    labels[15, 15, 4] = Label.ROI  # the same fruit in the open
    points = viewpoints(GEO, torch.zeros(0, 2, 3, dtype=torch.float64), ObservabilityConfig(spacing=0.4))
    mask = observable_mask(labels, GEO, points)
    assert not mask[7, 7, 4]
    assert mask[15, 15, 4]


def test_cells_out_of_range_of_every_viewpoint_are_not_observable():
    labels = free_world()
    labels[19, 19, 5] = Label.OCCUPIED
    near = torch.tensor([[1.5, 1.5, 0.5]], dtype=torch.float64)
    far = torch.tensor([[0.05, 0.05, 0.5]], dtype=torch.float64)  # 2.62 m away
    assert observable_mask(labels, GEO, near, max_range=1.0)[19, 19, 5]
    assert not observable_mask(labels, GEO, far, max_range=1.0)[19, 19, 5]
    assert observable_mask(labels, GEO, far, max_range=3.0)[19, 19, 5]


def test_viewpoints_avoid_plant_boxes_and_stay_inside():
    boxes = torch.tensor([[[0.5, 0.5, 0.0], [1.5, 1.5, 0.9]]], dtype=torch.float64)
    points = viewpoints(GEO, boxes, ObservabilityConfig(spacing=0.25, margin=0.1))
    assert points.shape[0] > 20
    inside_box = ((points >= boxes[0, 0]) & (points <= boxes[0, 1])).all(-1)
    assert not inside_box.any()
    assert (points >= 0.1 - 1e-9).all() and (points <= torch.tensor(GEO.upper, dtype=torch.float64) - 0.1 + 1e-9).all()


def test_scene_observability_is_cached_per_scene_and_accounts_for_other_plants():
    config = SceneConfig(world_size=(1.6, 1.6, 1.0), resolution=0.04, num_plants=2, min_spacing=0.1, wall_margin=0.05)
    scene = make_scene(config, seed=1)
    look = ObservabilityConfig(spacing=0.35)
    first = observable_cells(scene, look)
    assert observable_cells(make_scene(config, seed=1), look) is first  # same seed and layout: cached
    labels = scene.ground_truth.labels
    solid = labels >= Label.OCCUPIED
    assert first.any() and not (first & ~solid).any()
    assert int(first.sum()) < int(solid.sum())  # some cells are hidden
    # Each plant alone is at least as visible as with its neighbour in the scene.
    for keep in range(2):
        alone = labels.clone()
        other = scene.plants[1 - keep]
        lo = scene.ground_truth.geometry.world_to_cell(torch.tensor(other.box_min, dtype=torch.float64))
        hi = scene.ground_truth.geometry.world_to_cell(torch.tensor(other.box_max, dtype=torch.float64))
        lo, hi = lo.clamp(min=0), torch.minimum(hi + 1, torch.tensor(labels.shape))
        alone[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = Label.FREE
        points = viewpoints(scene.ground_truth.geometry, scene.collision_boxes, look)
        solo = observable_mask(alone, scene.ground_truth.geometry, points)
        mine = (alone >= Label.OCCUPIED) & first
        assert not (mine & ~solo).any()
