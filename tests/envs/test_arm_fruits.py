"""Fruit metrics in the arm env: the fruit in view forms a cluster matched to it; a red box
on no fruit, taken for fruit by the colour thresholding, shows as false ROI cells and a
cluster of its own, as the group's evaluator counts them."""

from __future__ import annotations

import pytest
import torch

from vpp.envs.arm import ArmConfig, ArmEnv
from vpp.envs.arm_sim import FRUIT_RGBA, camera_rotation
from vpp.evaluation.fruits import FRUIT_KEYS, belief_roi_cells, env_fruit_metrics, match_fruits, roi_clusters
from vpp.world.labels import Label

# One fruiting plant straight ahead of the start pose (the start looks along the plants' heading).
FACING = ArmConfig(
    world_size=(3.0, 2.4, 1.4), resolution=0.02, plant_offsets=((1.0, 0.0),), fruit_plants=1, image=(48, 36)
)


def _red_box_beside_the_view(env: ArmEnv) -> None:
    """A fruit-red 10 cm box 0.4 m ahead of each camera and 0.15 m to its side: off the
    plant's fruit, and no fruit in the ground truth."""
    for sim in env.sims:
        pose = sim.camera_pose()
        axes = camera_rotation(pose[3:6])
        sim.add_box(pose[:3] + 0.4 * axes[:, 0] + 0.15 * axes[:, 1], [0.05] * 3, FRUIT_RGBA)


@pytest.fixture(scope="module")
def box_or_not():
    """The env, its first frame's metrics without the box, and with it (a fresh belief)."""
    env = ArmEnv(num_envs=1, config=FACING, seed=0)
    env.reset()
    before = env_fruit_metrics(env, 0), env.found_cells("roi").clone()
    _red_box_beside_the_view(env)
    env.reset()  # the same start pose, its first frame now on the box too
    after = env_fruit_metrics(env, 0), env.found_cells("roi").clone()
    yield env, before, after
    env.close()


def test_the_fruit_in_view_forms_a_cluster_matched_to_it(box_or_not):
    env, (metrics, _), _ = box_or_not
    assert {f"fruit_{k}" for k in metrics} == set(FRUIT_KEYS)
    assert metrics["matched_clusters"] >= 1 and metrics["roi_percentage"] > 0
    assert metrics["true_roi_keys"] > 4 * metrics["false_roi_keys"]  # red pixels land in fruit cells
    # the matched cluster lies on the fruit it is matched to
    cells = env.geometry.unflat_index(belief_roi_cells(env.belief, 0))
    fruits = env.scene.fruits
    clusters = roi_clusters(cells, env.geometry)
    (i, j, _), *_ = match_fruits(clusters, fruits).pairs
    lo, hi = torch.tensor(fruits[i].box_min), torch.tensor(fruits[i].box_max)
    centre = torch.tensor(clusters[j].centre)
    assert ((centre >= lo) & (centre <= hi)).all()


def test_a_false_red_blob_shows_as_false_roi_cells_and_a_cluster(box_or_not):
    env, (plain, found_plain), (boxed, found_boxed) = box_or_not
    assert boxed["false_roi_keys"] >= plain["false_roi_keys"] + 10  # the box's face, believed ROI
    assert boxed["clusters"] == plain["clusters"] + 1  # a cluster of its own, matched to no fruit
    assert boxed["matched_clusters"] == plain["matched_clusters"]
    assert boxed["true_roi_keys"] == plain["true_roi_keys"]
    assert torch.equal(found_boxed, found_plain)  # found_cells lists true ROI cells only: blind to it
    believed = int((env.belief.labels()[0] == Label.ROI).sum())
    assert boxed["true_roi_keys"] + boxed["false_roi_keys"] == believed  # every ROI cell of the belief


def test_the_runner_records_the_false_cells_every_step(box_or_not):
    from vpp.evaluation import run_episodes

    env, _, _ = box_or_not
    forward = torch.tensor([0])
    records = run_episodes(env, lambda td: td.set("action", forward.clone()), 2, fruits=True)
    for key in FRUIT_KEYS:
        assert records[key].shape == (1, 2), key
    assert (records["fruit_false_roi_keys"] >= 10).all()  # the box stays in view as the camera nears it
    assert (records["fruit_clusters"] >= 2).all() and (records["fruit_matched_clusters"] >= 1).all()
