"""The P3D environment through its public interface: specs, resets, moves, episode ends."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

import vpp
from vpp.envs import P3DEnv
from vpp.scene import SceneConfig
from vpp.world.belief import KNOWN_BIT

#: A tiny world (30 x 30 x 20 cells): scenes and observability in milliseconds.
TINY = SceneConfig(world_size=(1.2, 1.2, 0.8), resolution=0.04, num_plants=1, wall_margin=0.1, plant_variants=2)
TINY_DICT = {
    "world_size": [1.2, 1.2, 0.8],
    "resolution": 0.04,
    "num_plants": 1,
    "wall_margin": 0.1,
    "plant_variants": 2,
}


@pytest.mark.parametrize("batch", [1, 4])
def test_transformed_env_passes_check_env_specs(batch):
    env = vpp.make_env(num_envs=batch, scene=TINY_DICT, max_steps=5)
    check_env_specs(env)


@pytest.mark.parametrize("mode", ["ideal", "probabilistic"])
def test_base_env_passes_check_env_specs(mode):
    check_env_specs(P3DEnv(num_envs=2, scene=TINY, belief_mode=mode))


def test_rollout_keeps_the_belief_inside_the_env():
    env = vpp.make_env(num_envs=2, scene=TINY_DICT, max_steps=5)
    td = env.rollout(3)
    assert "belief" not in td and "belief" not in td["next"]
    assert td["observation_map"].shape == (2, 3, 20, 18, 36)
    assert td["pose_history"].shape == (2, 3, 5, 6)
    for key in ("roi", "occupied", "roi_observable", "occupied_observable"):
        value = td["next", "coverage", key]
        assert ((value >= 0) & (value <= 1)).all()


def test_partial_reset_resets_only_flagged_envs():
    env = P3DEnv(num_envs=3, scene=TINY, seed=1)
    env.rollout(4, auto_reset=False, tensordict=env.reset())
    pose, belief = env.pose.clone(), env.belief.world.clone()
    seeds = [env.episode_scene(i).seed for i in range(3)]
    out = env.reset(TensorDict({"_reset": torch.tensor([[False], [True], [False]])}, batch_size=[3]))
    assert torch.equal(env.pose[[0, 2]], pose[[0, 2]])
    assert torch.equal(env.belief.world[[0, 2]], belief[[0, 2]])
    assert not torch.equal(env.pose[1], pose[1])
    assert env.episode_scene(1).seed != seeds[1] and env.episode_scene(0).seed == seeds[0]
    # the reset env starts with its first frame only: fewer known cells than before
    known = (env.belief.world >= KNOWN_BIT).sum(1)
    assert known[1] > 0 and known[1] < (belief[1] >= KNOWN_BIT).sum()
    assert torch.equal(out["pose_delta"][1], torch.zeros(6))


def test_start_pose_is_level_inside_the_workspace_and_outside_the_plants():
    env = P3DEnv(num_envs=8, scene=TINY, seed=2)
    env.reset()
    pose = env.pose
    assert (pose[:, 4:] == 0).all()  # level, no roll
    assert ((pose[:, :3] >= 0.05) & (pose[:, :3] <= torch.tensor([1.15, 1.15, 0.75]).double())).all()
    for b in range(8):
        boxes = env.episode_scene(b).scene.collision_boxes
        inside = ((pose[b, :3] >= boxes[:, 0]) & (pose[b, :3] <= boxes[:, 1])).all(-1)
        assert not inside.any()


def test_blocked_moves_report_collision_and_keep_the_pose():
    env = P3DEnv(num_envs=1, scene=TINY, seed=0)
    env.reset()
    # facing the +x wall from 0.1 m away: forward (0.2 m) would leave the workspace
    env.pose[:] = torch.tensor([[1.05, 0.6, 0.4, 0.0, 0.0, 0.0]], dtype=torch.float64)
    before = env.pose.clone()
    out = env.step(TensorDict({"action": torch.tensor([0])}, batch_size=[1]))["next"]
    assert bool(out["collision"]) and torch.equal(env.pose, before)
    assert torch.equal(out["pose_delta"], torch.zeros(1, 6))
    # a turn is always executed, and backward is free
    out = env.step(TensorDict({"action": torch.tensor([8])}, batch_size=[1]))["next"]
    assert not bool(out["collision"]) and env.pose[0, 3] == pytest.approx(math.radians(15))
    # into a plant's collision box: 0.1 m before its -x face, facing +x
    box = env.episode_scene(0).scene.collision_boxes[0]
    centre = (box[0] + box[1]) / 2
    assert float(box[1, 0] - box[0, 0]) > 0.1
    env.pose[:] = torch.tensor([[float(box[0, 0]) - 0.1, float(centre[1]), float(centre[2]), 0.0, 0.0, 0.0]])
    before = env.pose.clone()
    out = env.step(TensorDict({"action": torch.tensor([0])}, batch_size=[1]))["next"]
    assert bool(out["collision"]) and torch.equal(env.pose, before)


_MASK_ENV = P3DEnv(num_envs=1, scene=TINY, seed=0)
_MASK_ENV.reset()
_PITCH_LIMIT = math.radians(60.0)


@settings(max_examples=25, deadline=None)
@given(
    x=st.floats(0.0, 1.2),
    y=st.floats(0.0, 1.2),
    z=st.floats(0.0, 0.8),
    yaw=st.floats(-math.pi, math.pi),
    pitch=st.sampled_from([-_PITCH_LIMIT, 0.0, 0.3, _PITCH_LIMIT]),
)
def test_the_action_mask_says_which_actions_change_the_pose(x, y, z, yaw, pitch):
    """``action_mask[a]`` is True exactly when stepping ``a`` moves or turns the camera:
    refused moves (walls, plant boxes) and a pitch turn at the limit are False."""
    env = _MASK_ENV
    pose = torch.tensor([[x, y, z, yaw, pitch, 0.0]], dtype=torch.float64)
    env.pose[:] = pose
    mask = env.executable_actions()[0]
    for action in range(len(env.actions)):
        env.pose[:] = pose
        out = env.step(TensorDict({"action": torch.tensor([action])}, batch_size=[1]))["next"]
        changed = not torch.equal(env.pose, pose)
        assert bool(mask[action]) == changed, (env.actions.names[action], pose.tolist())
        # the step's own mask is the one of the pose it ends in
        assert torch.equal(out["action_mask"], env.executable_actions())
    assert mask[8] and mask[9]  # yaw always turns
    if pitch == _PITCH_LIMIT:
        assert not mask[7]  # pitch_down is at its limit
    if pitch == -_PITCH_LIMIT:
        assert not mask[6]


def test_truncation_is_not_termination():
    env = vpp.make_env(num_envs=2, scene=TINY_DICT, max_steps=3)
    td = env.rollout(3, break_when_any_done=False)
    assert td["next", "truncated"][:, -1].all() and not td["next", "truncated"][:, :-1].any()
    assert not td["next", "terminated"].any()
    assert td["next", "done"][:, -1].all()


def test_terminated_when_every_observable_roi_cell_is_found():
    env = vpp.make_env(num_envs=2, scene=TINY_DICT, max_steps=50)
    td = env.reset()
    base = env.base_env
    assert all(base.episode_scene(b).roi_observable.numel() > 0 for b in range(2))
    base.belief.world[0] |= KNOWN_BIT  # env 0 has seen everything
    td = env.rand_step(td)
    assert td["next", "terminated"].squeeze(-1).tolist() == [True, False]
    assert td["next", "coverage", "roi_observable"][0] == 1.0
    assert not td["next", "truncated"].any()


def test_the_same_seed_gives_the_same_rollout():
    def run(seed):
        env = vpp.make_env(num_envs=2, scene=TINY_DICT, max_steps=10, seed=seed)
        env.set_seed(seed)
        env.reset()
        actions = torch.tensor([[0, 8], [2, 6], [4, 1], [9, 7], [0, 0], [3, 5]])
        policy_steps = iter(actions)

        def policy(td):
            td["action"] = next(policy_steps)
            return td

        return env.rollout(6, policy=policy, break_when_any_done=False)

    a, b, c = run(5), run(5), run(6)
    for key in ("pose", "observation_map", "pose_history", "reward"):
        torch.testing.assert_close(a["next", key], b["next", key])
    assert not torch.equal(a["next", "pose"], c["next", "pose"])


def test_coverage_grows_in_ideal_mode():
    env = P3DEnv(num_envs=1, scene=TINY, seed=3)
    td = env.rollout(8)
    coverage = td["next", "coverage", "roi"].flatten()
    assert (coverage[1:] >= coverage[:-1]).all()
    # that the new counts add up to the found cells: tests/envs/test_base.py


def test_fixed_scene_and_scene_pool():
    fixed = P3DEnv(num_envs=2, scene=TINY, fixed_scene=True, scene_seed=11)
    fixed.reset()
    assert {fixed.episode_scene(b).seed for b in range(2)} == {11}
    pooled = P3DEnv(num_envs=4, scene=TINY, scene_pool=2, seed=100)
    seen = set()
    for _ in range(3):
        pooled.reset()
        seen |= {pooled.episode_scene(b).seed for b in range(4)}
    assert seen <= {100, 101}
    fresh = P3DEnv(num_envs=4, scene=TINY, seed=0)
    fresh.reset()
    assert len({fresh.episode_scene(b).seed for b in range(4)}) == 4


def test_bad_settings_name_the_value():
    with pytest.raises(ValueError, match="num_envs"):
        P3DEnv(num_envs=0, scene=TINY)
    with pytest.raises(ValueError, match="workspace_margin"):
        P3DEnv(num_envs=1, scene=TINY, workspace_margin=0.5)
    with pytest.raises(ValueError, match="unknown reward term 'nope'"):
        vpp.make_env(scene=TINY_DICT, reward={"terms": {"nope": 1.0}})
    with pytest.raises(ValueError, match="sensor keys"):
        vpp.make_env(scene=TINY_DICT, sensor={"lens": 1})


def test_coverage_outputs_match_the_belief_against_the_ground_truth():
    from vpp.sensor.observability import observable_cells
    from vpp.world import CoverageTargets

    for mode in ("ideal", "probabilistic"):
        env = P3DEnv(num_envs=2, scene=TINY, belief_mode=mode, seed=7)
        td = env.rollout(6)
        for b in range(2):
            scene = env.episode_scene(b).scene
            truth = scene.ground_truth.labels.unsqueeze(0)
            observable = observable_cells(scene, env.sampler.observability, use_cache=False).unsqueeze(0)
            row = env.belief.rows(torch.tensor([b]))
            for suffix, targets in (
                ("", CoverageTargets.from_ground_truth(truth)),
                ("_observable", CoverageTargets.from_ground_truth(truth, observable)),
            ):
                expected = row.coverage(targets)
                got = td["next", "coverage"][b, -1]
                assert got["roi" + suffix].item() == pytest.approx(float(expected.roi[0]))
                assert got["occupied" + suffix].item() == pytest.approx(float(expected.occupied[0]))
