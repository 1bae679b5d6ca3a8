"""Fruit metrics on hand-built cases: the belief's ROI cells, clusters, covered volume,
matching, volume accuracies, ROI keys."""

from __future__ import annotations

import pytest
import torch

from vpp.evaluation.fruits import (
    FRUIT_KEYS,
    RoiCluster,
    belief_roi_cells,
    covered_volume,
    fruit_metrics,
    match_fruits,
    roi_clusters,
    roi_keys,
)
from vpp.scene.fruit_labels import fruit_stats
from vpp.scene.templates import Fruit
from vpp.world import GridGeometry
from vpp.world.belief import BeliefMap
from vpp.world.labels import Label

GEO = GridGeometry((0.0, 0.0, 0.0), 0.1, (10, 10, 10))
FINE = GridGeometry((0.0, 0.0, 0.0), 0.01, (60, 40, 30))


def _cluster(centre, half=0.05):
    lo = tuple(c - half for c in centre)
    hi = tuple(c + half for c in centre)
    return RoiCluster(centre, lo, hi, 1)


def _fruit(centre, half=0.05):
    return Fruit(centre, tuple(c - half for c in centre), tuple(c + half for c in centre), 1)


def _block(lo, hi) -> torch.Tensor:
    """Cells ``(K, 3)`` of the box ``lo <= cell < hi``."""
    return torch.cartesian_prod(*(torch.arange(a, b) for a, b in zip(lo, hi, strict=True)))


def _seen(belief: BeliefMap, cells: torch.Tensor, roi: bool) -> torch.Tensor:
    """One scan hitting ``cells`` of env 0, as ROI points or not; their flat indices."""
    flat = belief.geometry.flat_index(cells)
    env = torch.zeros_like(flat)
    belief.integrate(env, flat, torch.full_like(flat, roi, dtype=torch.bool), env[:0], flat[:0])
    return flat


def test_clusters_are_connected_components_with_their_boxes():
    cells = torch.tensor([[1, 1, 1], [2, 1, 1], [2, 2, 1], [6, 6, 6], [7, 7, 7], [1, 1, 1]])  # a duplicate too
    by_26 = roi_clusters(cells, GEO, connectivity=26, min_cells=1)
    assert [c.num_cells for c in by_26] == [3, 2]  # the corner-to-corner pair joins in 26-connectivity
    assert by_26[0].box_min == pytest.approx((0.1, 0.1, 0.1)) and by_26[0].box_max == pytest.approx((0.3, 0.3, 0.2))
    assert by_26[1].centre == pytest.approx((0.7, 0.7, 0.7))
    assert [c.num_cells for c in roi_clusters(cells, GEO, min_cells=1)] == [3, 1, 1]  # 18: not at a corner
    assert [c.num_cells for c in roi_clusters(cells, GEO, connectivity=6, min_cells=1)] == [3, 1, 1]
    edge = torch.tensor([[1, 1, 1], [2, 2, 1]])  # sharing an edge: 18 joins, 6 does not
    assert len(roi_clusters(edge, GEO, min_cells=1)) == 1 and len(roi_clusters(edge, GEO, 6, min_cells=1)) == 2
    assert roi_clusters(torch.zeros(0, 3, dtype=torch.long), GEO) == []
    with pytest.raises(ValueError, match="connectivity"):
        roi_clusters(cells, GEO, connectivity=8)


def test_a_speck_of_nine_cells_is_no_cluster_and_ten_are():
    nine, ten = _block((1, 1, 1), (4, 4, 2)), _block((1, 1, 1), (6, 3, 2))  # 3 x 3 x 1, 5 x 2 x 1
    assert roi_clusters(nine, GEO) == []
    assert [c.num_cells for c in roi_clusters(ten, GEO)] == [10]
    apart = torch.cat((nine, nine + torch.tensor([0, 0, 2])))  # two specks a layer apart: 18 cells, no link
    assert roi_clusters(apart, GEO) == []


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
    assert match.volume_accuracy == (pytest.approx(1.0),) and match.volume_accuracy_rvp == (pytest.approx(1.0),)
    # two candidates: one cluster between two fruits goes to the closer one, greedily
    c, d = _fruit((0.0, 0.0, 0.5)), _fruit((0.15, 0.0, 0.5))
    between = _cluster((0.1, 0.0, 0.5), half=0.1)  # 0.10 m from c, 0.05 m from d
    match = match_fruits([between], [c, d])
    assert [(i, j) for i, j, _ in match.pairs] == [(1, 0)] and match.roi_percentage == 0.5
    assert match.volume_accuracy[0] == pytest.approx(0.125)  # (0.1 / 0.2) ** 3
    assert match.volume_accuracy_rvp[0] == pytest.approx(-6.0)  # 1 - |8 - 1| / 1: eight times too big
    assert match_fruits([], [c]).roi_percentage == 0.0


def test_a_fruit_is_located_by_the_middle_of_its_box_as_the_evaluator_does():
    # cells bunched at the low end: their mean lies at x = 0.15 m, the box's middle at 0.4 m
    lopsided = Fruit((0.15, 0.0, 0.5), (0.0, -0.05, 0.45), (0.8, 0.05, 0.55), 30)
    near_middle, near_mean = _cluster((0.55, 0.0, 0.5)), _cluster((0.0, 0.0, 0.5))
    assert match_fruits([near_middle], [lopsided]).pairs == ((0, 0, pytest.approx(0.15)),)
    assert match_fruits([near_mean], [lopsided]).roi_percentage == 0.0  # 0.40 m from the middle


def test_the_evaluators_volume_accuracy_spans_the_cell_centres():
    # a fruit of 4 x 4 x 4 cells of 1 cm, its cluster 4 x 4 x 6: centre spans 3 x 3 x 3 and 3 x 3 x 5 cells
    fruit = Fruit((0.02, 0.02, 0.02), (0.0, 0.0, 0.0), (0.04, 0.04, 0.04), 64)
    tall = RoiCluster((0.02, 0.02, 0.03), (0.0, 0.0, 0.0), (0.04, 0.04, 0.06), 96)
    match = match_fruits([tall], [fruit], resolution=0.01)
    assert match.volume_accuracy == (pytest.approx(4 / 6),)  # vpp: outer faces, smaller over larger
    assert match.volume_accuracy_rvp == (pytest.approx(1 - 2 / 3),)  # 1 - |45 - 27| / 27
    assert match_fruits([tall], [fruit]).volume_accuracy_rvp == (pytest.approx(0.5),)  # no resolution: the boxes


def test_roi_keys_count_found_cells_by_their_true_label():
    truth = torch.full((10,), int(Label.FREE), dtype=torch.uint8)
    truth[[2, 3]] = int(Label.ROI)
    truth[5] = int(Label.OCCUPIED)
    assert roi_keys(torch.tensor([2, 3, 5, 7]), truth) == (2, 2)


@pytest.mark.parametrize("mode", ["probabilistic", "ideal"])
def test_the_beliefs_roi_cells_are_what_a_full_label_pass_finds(mode):
    g = torch.Generator().manual_seed(0)
    truth = torch.randint(1, 4, (1, *FINE.shape), dtype=torch.uint8, generator=g)
    belief = BeliefMap(FINE, batch_size=2, mode=mode)
    n = FINE.num_cells
    if mode == "ideal":
        belief.reset(truth)
        belief.mark_observed(torch.randint(0, 2, (n,), generator=g), torch.randint(0, n, (n,), generator=g))
    else:
        hits = torch.randint(0, n, (3, n // 20), generator=g)
        for scan in hits:  # ROI or not at random: some cells end occupied but not ROI
            env = torch.randint(0, 2, scan.shape, generator=g)
            roi = torch.rand(scan.shape, generator=g) < 0.5
            free = torch.randint(0, n, scan.shape, generator=g)
            belief.integrate(env, scan, roi, env, free)
        # hit as ROI once, then passed three times: free again, its ROI log-odds still above 0
        cleared, env = hits[0, :500], torch.zeros(500, dtype=torch.long)
        belief.integrate(env, cleared, torch.ones(500, dtype=torch.bool), env[:0], cleared[:0])
        for _ in range(3):
            belief.integrate(env[:0], cleared[:0], env[:0].bool(), env, cleared)
    labels = belief.labels().reshape(2, -1)
    for b in range(2):
        expected = torch.nonzero(labels[b] == Label.ROI).reshape(-1)
        assert expected.numel() > 100
        assert torch.equal(belief_roi_cells(belief, b), expected)


def test_false_roi_cells_and_their_cluster_show_beside_the_true_fruit():
    truth = torch.full(FINE.shape, int(Label.FREE), dtype=torch.uint8)
    fruit_cells = _block((10, 10, 10), (16, 16, 16))  # a 6 cm cube fruit
    truth[tuple(fruit_cells.T)] = int(Label.ROI)
    index = torch.zeros(FINE.shape, dtype=torch.int16)
    index[tuple(fruit_cells.T)] = 1
    fruits = fruit_stats(index, FINE)
    belief = BeliefMap(FINE, batch_size=1, mode="probabilistic")
    _seen(belief, fruit_cells[fruit_cells[:, 0] == 10], roi=True)  # its front face, 36 cells
    _seen(belief, _block((40, 20, 5), (44, 24, 7)), roi=True)  # a red blob on no fruit: 32 false cells
    _seen(belief, _block((40, 5, 20), (43, 8, 21)), roi=True)  # a false speck of 9 cells
    _seen(belief, _block((30, 30, 5), (34, 34, 7)), roi=False)  # foliage: occupied, not ROI
    metrics = fruit_metrics(belief_roi_cells(belief, 0), FINE, fruits, truth.reshape(-1))
    assert {f"fruit_{k}" for k in metrics} == set(FRUIT_KEYS)
    assert metrics["true_roi_keys"] == 36 and metrics["false_roi_keys"] == 32 + 9
    assert metrics["clusters"] == 2 and metrics["matched_clusters"] == 1  # the fruit's and the blob's
    assert metrics["roi_percentage"] == 1.0
    # the face is 1 cell deep of 6: a sixth of the box, 0 of the evaluator's centre span (one layer)
    assert metrics["volume_accuracy"] == pytest.approx(1 / 6)
    assert metrics["volume_accuracy_rvp"] == pytest.approx(0.0, abs=1e-9)
    assert metrics["covered_volume"] == pytest.approx(1 / 6, abs=0.02)
    # seen whole, the fruit's cluster is the fruit: both accuracies 1
    _seen(belief, fruit_cells, roi=True)
    whole = fruit_metrics(belief_roi_cells(belief, 0), FINE, fruits, truth.reshape(-1))
    assert whole["volume_accuracy"] == pytest.approx(1.0) and whole["volume_accuracy_rvp"] == pytest.approx(1.0)
    assert whole["covered_volume"] == pytest.approx(1.0) and whole["true_roi_keys"] == 216


def test_a_fully_known_p3d_scene_finds_every_fruit():
    import vpp
    from vpp.evaluation.fruits import env_fruit_metrics
    from vpp.world.belief import KNOWN_BIT

    tiny = {"world_size": [1.6, 1.6, 1.0], "resolution": 0.02, "num_plants": 2, "min_spacing": 0.1}
    env = vpp.make_env(num_envs=1, scene=tiny | {"wall_margin": 0.05, "plant_variants": 2}, seed=3)
    env.reset()
    base = env.base_env
    scene = base.episode_scene(0).scene
    before = env_fruit_metrics(base, 0)
    base.belief.world |= KNOWN_BIT  # every cell seen
    after = env_fruit_metrics(base, 0)
    assert after["roi_percentage"] == 1.0 and after["covered_volume"] > 0.95
    assert after["false_roi_keys"] == 0 and after["true_roi_keys"] == sum(f.num_cells for f in scene.fruits)
    assert after["clusters"] >= len(scene.fruits) and after["volume_accuracy_rvp"] > 0.9
    assert before["roi_percentage"] <= after["roi_percentage"]
