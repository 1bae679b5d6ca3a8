"""BeliefMap: ideal and OctoMap (probabilistic) update semantics, counts and coverage."""

from __future__ import annotations

import pytest
import torch

from vpp.world import BeliefMap, CoverageTargets, GridGeometry, Label
from vpp.world.belief import log_odds_from_code

GEO = GridGeometry((0.0, 0.0, 0.0), 0.1, (4, 3, 2))


def truth(batch: int = 2) -> torch.Tensor:
    labels = torch.full((batch, *GEO.shape), int(Label.FREE), dtype=torch.uint8)
    labels[:, 1, 1, 0] = Label.OCCUPIED
    labels[:, 2, 1, 0] = Label.ROI
    labels[1, 3, 2, 1] = Label.ROI
    return labels


def flat(i: int, j: int, k: int) -> int:
    return int(GEO.flat_index(torch.tensor([i, j, k])))


def test_ideal_cells_take_true_labels_and_count_once():
    belief = BeliefMap(GEO, batch_size=2)
    belief.reset(truth())
    assert belief.labels().max() == Label.UNKNOWN
    cells = torch.tensor([flat(0, 0, 0), flat(1, 1, 0), flat(2, 1, 0), flat(2, 1, 0)])
    counts = belief.mark_observed(torch.tensor([0, 0, 0, 1]), cells)
    assert counts.tolist() == [[0, 1, 1, 1], [0, 0, 0, 1]]
    labels = belief.labels().reshape(2, -1)
    assert labels[0, cells[:3]].tolist() == [Label.FREE, Label.OCCUPIED, Label.ROI]
    assert int((labels[0] != 0).sum()) == 3 and int((labels[1] != 0).sum()) == 1
    # Seeing the same cells again finds nothing new.
    assert belief.mark_observed(torch.tensor([0, 0, 0, 1]), cells).sum() == 0


def test_ideal_observed_at_is_whether_a_cell_was_seen():
    belief = BeliefMap(GEO, batch_size=2)
    belief.reset(truth())
    belief.mark_observed(torch.tensor([0, 1]), torch.tensor([flat(1, 1, 0), flat(2, 1, 0)]))
    cells = torch.tensor([[flat(1, 1, 0), flat(2, 1, 0), -1]] * 2)
    assert belief.observed_at(cells).tolist() == [[True, False, False], [False, True, False]]
    # the same as a known label, which a seen cell holds
    assert torch.equal(belief.observed_at(cells), belief.labels_at(cells) != Label.UNKNOWN)
    with pytest.raises(ValueError, match="ideal"):
        _prob().observed_at(cells)


def test_ideal_partial_reset_forgets_only_masked_envs():
    belief = BeliefMap(GEO, batch_size=2)
    belief.reset(truth())
    belief.mark_observed(torch.tensor([0, 1]), torch.tensor([flat(2, 1, 0)] * 2))
    new_truth = torch.full((1, *GEO.shape), int(Label.OCCUPIED), dtype=torch.uint8)
    belief.reset(new_truth, env_mask=torch.tensor([False, True]))
    assert belief.known_counts().tolist() == [[GEO.num_cells - 1, 0, 0, 1], [GEO.num_cells, 0, 0, 0]]
    assert belief.mark_observed(torch.tensor([1]), torch.tensor([0])).tolist() == [[0, 0, 0, 0], [0, 0, 1, 0]]


def test_ideal_needs_truth_and_matching_shapes():
    belief = BeliefMap(GEO, batch_size=2)
    with pytest.raises(ValueError, match="ground truth"):
        belief.reset()
    with pytest.raises(ValueError, match="does not match"):
        belief.reset(torch.ones(2, 4, 3, 3, dtype=torch.uint8))
    with pytest.raises(ValueError, match="mode"):
        BeliefMap(GEO, batch_size=1, mode="octomap")


def test_storage_is_at_most_two_bytes_per_cell():
    for mode, expected in (("ideal", 1), ("probabilistic", 2)):
        belief = BeliefMap(GridGeometry((0, 0, 0), 0.01, (40, 40, 15)), batch_size=3, mode=mode)
        tensors = [belief.world] if mode == "ideal" else [belief.occupancy, belief.roi]
        total = sum(t.numel() * t.element_size() for t in tensors)
        assert belief.bytes_per_cell == expected
        assert total <= 2 * 3 * 40 * 40 * 15 + 3 * 3  # plus at most 3 bytes of word padding per env


def _prob() -> BeliefMap:
    return BeliefMap(GEO, batch_size=2, mode="probabilistic")


def _no(x: torch.Tensor) -> torch.Tensor:
    return x[:0]


def test_probabilistic_free_then_hit_becomes_occupied_after_enough_hits():
    belief = _prob()
    env, cell = torch.tensor([0]), torch.tensor([flat(1, 1, 0)])
    for _ in range(3):  # seen free three times: -1.2
        belief.integrate(_no(env), _no(cell), _no(env).bool(), env, cell)
    assert log_odds_from_code(belief.occupancy[0, cell]).item() == pytest.approx(-1.2)
    labels, counts = [], []
    for _ in range(3):
        counts.append(belief.integrate(env, cell, torch.tensor([False]), _no(env), _no(cell))[0].tolist())
        labels.append(int(belief.labels().reshape(2, -1)[0, cell]))
    # -1.2 + 0.85 = -0.35 (free), + 0.85 = 0.5 (occupied), + 0.85 = 1.35 (still occupied)
    assert labels == [Label.FREE, Label.OCCUPIED, Label.OCCUPIED]
    assert counts == [[0, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 0]]  # counted when it changed


def test_probabilistic_clamps_log_odds():
    belief = _prob()
    env, cell = torch.tensor([1]), torch.tensor([flat(3, 2, 1)])
    for _ in range(20):
        belief.integrate(env, cell, torch.tensor([True]), _no(env), _no(cell))
    assert log_odds_from_code(belief.occupancy[1, cell]).item() == pytest.approx(3.5)
    assert log_odds_from_code(belief.roi[1, cell]).item() == pytest.approx(3.5)
    for _ in range(20):
        belief.integrate(_no(env), _no(cell), _no(env).bool(), env, cell)
    assert log_odds_from_code(belief.occupancy[1, cell]).item() == pytest.approx(-2.0)
    # One hit after clamping at the bottom: -2.0 + 0.85, still free.
    belief.integrate(env, cell, torch.tensor([False]), _no(env), _no(cell))
    assert log_odds_from_code(belief.occupancy[1, cell]).item() == pytest.approx(-1.15)
    assert int(belief.labels().reshape(2, -1)[1, cell]) == Label.FREE


def test_probabilistic_one_update_per_scan_hit_beats_pass_roi_beats_non_roi():
    belief = _prob()
    env = torch.tensor([0, 0, 0])
    cell = torch.tensor([flat(2, 1, 0)] * 3)
    # The same cell is hit by a ROI point and a non-ROI point and passed by a ray.
    counts = belief.integrate(env[:2], cell[:2], torch.tensor([True, False]), env[:1], cell[:1])
    assert log_odds_from_code(belief.occupancy[0, cell[0]]).item() == pytest.approx(0.85)
    assert log_odds_from_code(belief.roi[0, cell[0]]).item() == pytest.approx(0.85)
    assert counts[0].tolist() == [0, 0, 0, 1]
    # Passed twice in one scan counts as one miss.
    other = torch.tensor([flat(0, 0, 0)] * 2)
    belief.integrate(_no(env), _no(other), _no(env).bool(), env[:2], other)
    assert log_odds_from_code(belief.occupancy[0, other[0]]).item() == pytest.approx(-0.4)


def test_probabilistic_roi_lost_by_non_roi_hits():
    belief = _prob()
    env, cell = torch.tensor([0]), torch.tensor([flat(2, 1, 0)])
    belief.integrate(env, cell, torch.tensor([True]), _no(env), _no(cell))
    assert int(belief.labels().reshape(2, -1)[0, cell]) == Label.ROI
    counts = [belief.integrate(env, cell, torch.tensor([False]), _no(env), _no(cell)) for _ in range(3)]
    # roi log-odds 0.85 -> 0.45 -> 0.05 -> -0.35: ROI twice more, then occupied.
    assert int(belief.labels().reshape(2, -1)[0, cell]) == Label.OCCUPIED
    assert [c[0].tolist() for c in counts] == [[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 1, 0]]


def test_probabilistic_reset_and_errors():
    belief = _prob()
    env, cell = torch.tensor([0, 1]), torch.tensor([3, 3])
    belief.integrate(env, cell, torch.tensor([True, True]), _no(env), _no(cell))
    belief.reset(env_mask=torch.tensor([True, False]))
    assert belief.known_counts()[:, Label.ROI].tolist() == [0, 1]
    with pytest.raises(ValueError, match="ideal"):
        belief.mark_observed(env, cell)
    with pytest.raises(ValueError, match="does not hold the ground truth"):
        belief.reset(truth())


@pytest.mark.parametrize("observable", [False, True])
def test_coverage_against_ground_truth(observable):
    gt = truth()
    mask = None
    if observable:
        mask = torch.ones_like(gt, dtype=torch.bool)
        mask[1, 3, 2, 1] = False  # env 1's second fruit cell cannot be seen
    targets = CoverageTargets.from_ground_truth(gt, mask)
    belief = BeliefMap(GEO, batch_size=2)
    belief.reset(gt)
    belief.mark_observed(torch.tensor([0, 1, 1]), torch.tensor([flat(2, 1, 0), flat(2, 1, 0), flat(1, 1, 0)]))
    cov = belief.coverage(targets)
    assert cov.roi_total.tolist() == ([1, 1] if observable else [1, 2])
    assert cov.roi.tolist() == ([1.0, 1.0] if observable else [1.0, 0.5])
    assert cov.occupied.tolist() == [0.0, 1.0]


def test_coverage_of_probabilistic_belief_counts_roi_as_occupied():
    gt = truth()
    targets = CoverageTargets.from_ground_truth(gt)
    belief = _prob()
    # env 0 sees the occupied cell as ROI (a false positive colour): occupied is covered.
    belief.integrate(
        torch.tensor([0]),
        torch.tensor([flat(1, 1, 0)]),
        torch.tensor([True]),
        torch.tensor([0])[:0],
        torch.tensor([0])[:0],
    )
    cov = belief.coverage(targets)
    assert cov.occupied_found.tolist() == [1, 0]
    assert cov.roi_found.tolist() == [0, 0]


def test_beliefs_on_cuda_match_cpu():
    if not torch.cuda.is_available():
        pytest.skip("no CUDA device on this machine")
    cpu, gpu = _prob(), BeliefMap(GEO, batch_size=2, mode="probabilistic", device="cuda")
    env, cell = torch.tensor([0, 1, 1]), torch.tensor([3, 4, 4])
    roi = torch.tensor([True, False, True])
    assert torch.equal(cpu.integrate(env, cell, roi, env, cell + 1), gpu.integrate(env, cell, roi, env, cell + 1).cpu())
    assert torch.equal(cpu.labels(), gpu.labels().cpu())
