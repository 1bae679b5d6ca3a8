"""The ROI-aware sampling planner (rvp): it aims at ROI frontiers and walks to its view."""

from __future__ import annotations

import math

import pytest
import torch

import vpp
from vpp.agents.baselines import RoiSamplingPlanner
from vpp.sensor.camera import rotation_from_ypr
from vpp.world.belief import KNOWN_BIT

TINY = {"world_size": [1.6, 1.6, 1.0], "resolution": 0.04, "num_plants": 2, "min_spacing": 0.1, "wall_margin": 0.05}
TINY["plant_variants"] = 2


def _env(seed: int = 2):
    env = vpp.make_env(num_envs=1, scene=TINY, max_steps=50, seed=seed)
    return env, env.reset()


def test_the_plan_looks_at_the_unknown_side_of_a_found_fruit():
    env, _ = _env()
    base = env.base_env
    geo = base.geometry
    fruit = int(base.episode_scene(0).roi[0])
    world = base.belief.world
    world |= KNOWN_BIT  # everything known, with its true label ...
    centre = geo.unflat_index(torch.tensor([fruit]))[0]
    grid = torch.stack(torch.meshgrid(*[torch.arange(-3, 4)] * 3, indexing="ij"), -1).reshape(-1, 3) + centre
    grid = grid[geo.contains_cell(grid) & (grid != centre).any(-1)]
    world[0, geo.flat_index(grid)] &= 0x7F  # ... but a block around one fruit cell, the cell itself known
    # only ROI-frontier views: each must come from the one found fruit cell next to unknown space
    planner = RoiSamplingPlanner(base, seed=0, cost_weight=0.0, frontier_candidates=0, random_candidates=0)
    planner.plan([0])
    goal = planner.goal[0]
    # the view aims exactly at an ROI frontier: a fruit cell with a face neighbour in the block
    fruit_cells = geo.unflat_index(base.episode_scene(0).roi)
    faces = torch.cat((torch.eye(3, dtype=torch.long), -torch.eye(3, dtype=torch.long)))
    offsets = fruit_cells[:, None] + faces[None] - centre
    in_block = (offsets.abs().amax(-1) <= 3) & (offsets != 0).any(-1)
    known = ((fruit_cells - centre).abs().amax(-1) > 3) | (fruit_cells == centre).all(-1)
    frontier = geo.cell_to_world(fruit_cells[in_block.any(-1) & known].double())
    axis = rotation_from_ypr(goal[3:6])[:, 0]
    off_axis = torch.linalg.cross(frontier - goal[:3], axis.expand_as(frontier)).norm(dim=-1)
    assert float(off_axis.min()) < 1e-6
    assert bool(base.move_allowed(goal[None, :3].to(base.pose.dtype))[0])
    assert planner.planning_ms and planner.planning_ms[0] > 0


def test_the_walk_reaches_the_chosen_view_with_the_discrete_actions():
    env, td = _env(seed=4)
    base = env.base_env
    actions = base.actions
    names = actions.names
    goal = base.pose.clone()
    for name in ["yaw_left"] * 3 + ["pitch_down", "up"]:
        step = actions.apply(goal, torch.tensor([names.index(name)]))
        if actions.is_move(torch.tensor([names.index(name)]))[0] and not base.move_allowed(step[:, :3])[0]:
            continue
        goal = step
    planner = RoiSamplingPlanner(base, seed=0)
    planner.goal[0], planner.has_goal[0], planner.budget[0] = goal[0].cpu(), True, 20
    td["is_init"][:] = False  # mid-episode: keep the goal set above
    out = env.rollout(6, policy=planner, tensordict=td, auto_reset=False, break_when_any_done=False)
    poses = out["next", "pose"][0]
    wrap = lambda a: torch.remainder(a + math.pi, 2 * math.pi) - math.pi  # noqa: E731
    close = ((poses[:, :3] - goal[0, :3]).norm(dim=-1) < 1e-6) & (wrap(poses[:, 3] - goal[0, 3]).abs() < 1e-6)
    close &= (poses[:, 4] - goal[0, 4]).abs() < 1e-6
    assert bool(close.any()), "the planner never reached its goal pose"
    assert int(close.nonzero()[0]) <= 4  # one action per step of the distance: at most five


def test_bad_planner_options_are_refused():
    env, _ = _env()
    with pytest.raises(ValueError, match="view_distance"):
        RoiSamplingPlanner(env, view_distance=(0.5, 0.1))
    with pytest.raises(ValueError, match="at least one candidate"):
        RoiSamplingPlanner(env, roi_candidates=0, frontier_candidates=0, random_candidates=0)


def test_a_refused_move_is_not_tried_again_from_the_same_pose():
    env, td = _env(seed=4)
    base = env.base_env
    names = base.actions.names
    move = next(  # a move the env allows from here
        a for a in range(6) if bool(base.move_allowed(base.actions.apply(base.pose, torch.tensor([a]))[:, :3])[0])
    )
    goal = base.actions.apply(base.pose, torch.tensor([move]))  # one step away
    planner = RoiSamplingPlanner(base, seed=0)
    planner.goal[0], planner.has_goal[0], planner.budget[0] = goal[0].cpu(), True, 20
    td["is_init"][:] = False
    assert planner(td)["action"].item() == move, names[move]
    td["collision"][:] = True  # the env refused it (an arm's inverse kinematics can), the pose stayed
    assert planner(td)["action"].item() != move
