"""Fruit metrics on hand-built cases: clusters, covered volume, matching, ROI keys."""

from __future__ import annotations

import pytest
import torch

from vpp.evaluation.fruits import RoiCluster, covered_volume, match_fruits, roi_clusters, roi_keys
from vpp.scene.templates import Fruit
from vpp.world import GridGeometry
from vpp.world.labels import Label

GEO = GridGeometry((0.0, 0.0, 0.0), 0.1, (10, 10, 10))


def _cluster(centre, half=0.05):
    lo = tuple(c - half for c in centre)
    hi = tuple(c + half for c in centre)
    return RoiCluster(centre, lo, hi, 1)


def _fruit(centre, half=0.05):
    return Fruit(centre, tuple(c - half for c in centre), tuple(c + half for c in centre), 1)


def test_clusters_are_connected_components_with_their_boxes():
    cells = torch.tensor([[1, 1, 1], [2, 1, 1], [2, 2, 1], [6, 6, 6], [7, 7, 7], [1, 1, 1]])  # a duplicate too
    by_26 = roi_clusters(cells, GEO)
    assert [c.num_cells for c in by_26] == [3, 2]  # the diagonal pair joins in 26-connectivity
    assert by_26[0].box_min == pytest.approx((0.1, 0.1, 0.1)) and by_26[0].box_max == pytest.approx((0.3, 0.3, 0.2))
    assert by_26[1].centre == pytest.approx((0.7, 0.7, 0.7))
    assert [c.num_cells for c in roi_clusters(cells, GEO, connectivity=6)] == [3, 1, 1]
    assert roi_clusters(torch.zeros(0, 3, dtype=torch.long), GEO) == []
    with pytest.raises(ValueError, match="connectivity"):
        roi_clusters(cells, GEO, connectivity=8)


def test_covered_volume_is_the_share_of_fruit_boxes_inside_cluster_boxes():
    fruit = Fruit((0.5, 0.5, 0.5), (0.4, 0.4, 0.4), (0.6, 0.6, 0.6), 8)
    half = RoiCluster((0.45, 0.5, 0.5), (0.3, 0.3, 0.3), (0.5, 0.7, 0.7), 8)  # covers x < 0.5: half the fruit
    assert covered_volume([half], [fruit], resolution=0.01) == pytest.approx(0.5, abs=0.02)
    # a second box over a quarter of the other half: 1/2 + 1/8
    assert covered_volume([half, _cluster((0.55, 0.5, 0.5))], [fruit], resolution=0.01) == pytest.approx(
        0.625, abs=0.02
    )
    assert covered_volume([], [fruit]) == 0.0 and covered_volume([half], []) == 0.0


def test_matching_matched_too_far_and_two_candidates():
    a, b = _fruit((0.0, 0.0, 0.5)), _fruit((1.0, 0.0, 0.5))
    near_a = _cluster((0.05, 0.0, 0.5))
    far = _cluster((1.25, 0.0, 0.5))  # 0.25 m from b: beyond 0.20 m
    match = match_fruits([far, near_a], [a, b])
    assert match.pairs == ((0, 1, pytest.approx(0.05)),) and match.roi_percentage == 0.5
    assert match.volume_accuracy == (pytest.approx(1.0),)
    # two candidates: one cluster between two fruits goes to the closer one, greedily
    c, d = _fruit((0.0, 0.0, 0.5)), _fruit((0.15, 0.0, 0.5))
    between = _cluster((0.1, 0.0, 0.5), half=0.1)  # 0.10 m from c, 0.05 m from d
    match = match_fruits([between], [c, d])
    assert [(i, j) for i, j, _ in match.pairs] == [(1, 0)] and match.roi_percentage == 0.5
    assert match.volume_accuracy[0] == pytest.approx(0.125)  # (0.1 / 0.2) ** 3
    assert match_fruits([], [c]).roi_percentage == 0.0


def test_roi_keys_count_found_cells_by_their_true_label():
    truth = torch.full((10,), int(Label.FREE), dtype=torch.uint8)
    truth[[2, 3]] = int(Label.ROI)
    truth[5] = int(Label.OCCUPIED)
    assert roi_keys(torch.tensor([2, 3, 5, 7]), truth) == (2, 2)


def test_a_fully_known_p3d_scene_finds_every_fruit():
    import vpp
    from vpp.evaluation.fruits import fruit_metrics
    from vpp.world.belief import KNOWN_BIT

    tiny = {"world_size": [1.6, 1.6, 1.0], "resolution": 0.02, "num_plants": 2, "min_spacing": 0.1}
    env = vpp.make_env(num_envs=1, scene=tiny | {"wall_margin": 0.05, "plant_variants": 2}, seed=3)
    env.reset()
    base = env.base_env
    scene = base.episode_scene(0).scene
    before = fruit_metrics(base.found_cells("roi")[0], base.geometry, scene.fruits)
    base.belief.world |= KNOWN_BIT  # every cell seen
    truth = scene.ground_truth.labels.reshape(-1)
    after = fruit_metrics(base.found_cells("roi")[0], base.geometry, scene.fruits, truth=truth)
    assert after["roi_percentage"] == 1.0 and after["covered_volume"] > 0.95
    assert after["false_roi_keys"] == 0 and after["true_roi_keys"] == sum(f.num_cells for f in scene.fruits)
    assert before["roi_percentage"] <= after["roi_percentage"]
