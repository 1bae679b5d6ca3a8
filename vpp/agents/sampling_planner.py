"""``rvp``: an ROI-aware sampling view planner, after the planner the paper compares against.

Each plan samples candidate views around *targets* and takes the one with the best
utility; the camera then walks to it with the same discrete actions as every other policy,
so the planner is judged on the same moves. Targets are

- **ROI frontiers**: found ROI cells with an unknown face neighbour (the unseen rest of a
  fruit), ``roi_candidates`` per plan;
- **general frontiers**: found solid cells with an unknown face neighbour (the occluded
  side of the foliage), ``frontier_candidates`` per plan;
- ``random_candidates`` random views in the workspace, so there is something to choose
  before anything is found.

A view on a target sits at a random distance in ``view_distance`` and a random direction
(elevation in ``elevation_deg``) from it, looking at it; views outside the workspace or in
a plant box are dropped. Utility = gain / (best gain of this plan) - ``cost_weight`` x
(the steps needed to get there: metres over the move step plus angles over the turn
step); the gain is :class:`~vpp.agents.view_gain.ViewGain` through the belief.

Walking: each step takes the allowed action that brings the pose closest to the view (the
same step-count distance). A new plan is made when the view is reached, when no action
gets closer, when the walk has taken twice its estimate, and at each episode start.
``planning_ms`` holds the time of every plan (the evaluation runner records the time of
every decision).

>>> import vpp
>>> tiny = {"world_size": [1.2, 1.2, 0.8], "resolution": 0.04, "num_plants": 1, "wall_margin": 0.1}
>>> env = vpp.make_env(num_envs=2, scene=tiny | {"plant_variants": 2})
>>> planner = RoiSamplingPlanner(env, seed=0)
>>> planner(env.reset())["action"].shape
torch.Size([2])
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from vpp.agents.policy import EnvPolicy
from vpp.agents.view_gain import ViewGain, has_face_neighbour
from vpp.world.labels import Label

__all__ = ["RoiSamplingPlanner"]


class RoiSamplingPlanner(EnvPolicy):
    """Sample views at ROI and general frontiers, score gain minus movement cost, walk there.

    Acts in the P3D env and in the arm env (which offers the same ``move_allowed``,
    ``found_cells``, belief, camera and workspace bounds).

    Args:
        env: the P3D env (transformed or not).
        seed: the planner's random stream.
        roi_candidates: views sampled per plan at ROI frontiers.
        frontier_candidates: views sampled per plan at general frontiers.
        random_candidates: views sampled per plan anywhere in the workspace.
        view_distance: ``(min, max)`` metres from a view to its target.
        elevation_deg: ``(min, max)`` elevation of the view above its target.
        cost_weight: utility lost per step of the walk (gains are scaled to 1 per plan).
        rays: of the :class:`~vpp.agents.view_gain.ViewGain`.
        roi_weight: of the :class:`~vpp.agents.view_gain.ViewGain`.
    """

    def __init__(
        self,
        env: EnvBase,
        seed: int = 0,
        roi_candidates: int = 24,
        frontier_candidates: int = 16,
        random_candidates: int = 8,
        view_distance: Sequence[float] = (0.3, 0.9),
        elevation_deg: Sequence[float] = (-20.0, 50.0),
        cost_weight: float = 0.02,
        rays: int = 16,
        roi_weight: float = 4.0,
    ) -> None:
        super().__init__(env, seed)
        if min(roi_candidates, frontier_candidates, random_candidates) < 0:
            raise ValueError("rvp: candidate counts must be >= 0")
        if roi_candidates + frontier_candidates + random_candidates < 1:
            raise ValueError("rvp: at least one candidate view per plan is needed")
        if not 0 < view_distance[0] <= view_distance[1]:
            raise ValueError(f"rvp: view_distance must be 0 < min <= max, got {tuple(view_distance)}")
        self.counts = (int(roi_candidates), int(frontier_candidates), int(random_candidates))
        self.view_distance = (float(view_distance[0]), float(view_distance[1]))
        self.elevation = (math.radians(elevation_deg[0]), math.radians(elevation_deg[1]))
        self.cost_weight = float(cost_weight)
        self.view_gain = ViewGain(self.env, rays=rays, roi_weight=roi_weight)
        B = self.env.batch_size[0]
        self.goal = torch.zeros(B, 6, dtype=torch.float64)
        self.has_goal = torch.zeros(B, dtype=torch.bool)
        self.budget = torch.zeros(B, dtype=torch.long)  # steps left for the current walk
        self.refused = torch.zeros(B, self.num_actions, dtype=torch.bool)  # refused from the current pose
        self.last_action: torch.Tensor | None = None
        self.planning_ms: list[float] = []

    # ------------------------------------------------------------------ walking
    def _distance(self, pose: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Steps between poses ``(..., 6)``: metres / move step + yaw and pitch / turn step."""
        actions = self.env.actions
        moved = (goal[..., :3] - pose[..., :3]).norm(dim=-1) / actions.move_step
        yaw = torch.remainder(goal[..., 3] - pose[..., 3] + math.pi, 2 * math.pi) - math.pi
        pitch = goal[..., 4] - pose[..., 4]
        return moved + (yaw.abs() + pitch.abs()) / actions.turn_step

    def _best_moves(self, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """For envs ``rows``: the allowed action closest to the goal, and the gain in distance."""
        env, A = self.env, self.num_actions
        pose = env.pose[rows].cpu().double()
        goal = self.goal[rows]
        candidates = env.actions.apply(pose.repeat_interleave(A, 0), torch.arange(A).repeat(rows.numel()))
        env_of = rows.repeat_interleave(A)
        blocked = (
            env.actions.is_move(torch.arange(A).repeat(rows.numel()))
            & ~env.move_allowed(candidates[:, :3].to(env.device, env.pose.dtype), env_of.to(env.device)).cpu()
        )
        blocked |= self.refused[rows].reshape(-1)
        after = self._distance(candidates, goal.repeat_interleave(A, 0))
        after = torch.where(blocked, torch.full_like(after, math.inf), after).reshape(-1, A)
        best = after.argmin(dim=-1)
        progress = self._distance(pose, goal) - after.gather(1, best[:, None]).squeeze(1)
        return best, progress

    # ------------------------------------------------------------------ planning
    def _frontier_targets(self, name: str, env_index: int, count: int) -> torch.Tensor:
        """Up to ``count`` found cells of class ``name`` with an unknown face neighbour (cell coords)."""
        if count == 0:
            return torch.zeros(0, 3, dtype=torch.long)
        env, geo = self.env, self.env.geometry
        flat = env.found_cells(name)[env_index]
        flat = flat[flat >= 0].to(env.device)
        if flat.numel() == 0:
            return torch.zeros(0, 3, dtype=torch.long)
        cells = geo.unflat_index(flat)
        open_side = has_face_neighbour(env.belief, torch.full_like(flat, env_index), cells, Label.UNKNOWN)
        frontier = cells[open_side].cpu()
        pick = torch.randperm(frontier.shape[0], generator=self.generator)[:count]
        return frontier[pick]

    def _views_of(self, targets: torch.Tensor) -> torch.Tensor:
        """One random view ``(K, 6)`` looking at each target point ``(K, 3)`` (metres)."""
        K = targets.shape[0]
        g = self.generator
        lo, hi = self.view_distance
        distance = lo + (hi - lo) * torch.rand(K, generator=g, dtype=torch.float64)
        azimuth = 2 * math.pi * torch.rand(K, generator=g, dtype=torch.float64)
        e0, e1 = self.elevation
        elevation = e0 + (e1 - e0) * torch.rand(K, generator=g, dtype=torch.float64)
        flat = torch.cos(elevation)
        offset = torch.stack((flat * torch.cos(azimuth), flat * torch.sin(azimuth), torch.sin(elevation)), dim=-1)
        position = targets + distance[:, None] * offset
        look = targets - position  # yaw and pitch of the direction to the target (pitch > 0: down)
        yaw = torch.atan2(look[:, 1], look[:, 0])
        limit = self.env.actions.pitch_limit
        pitch = torch.atan2(-look[:, 2], look[:, :2].norm(dim=-1)).clamp(-limit, limit)
        return torch.cat((position, torch.stack((yaw, pitch, torch.zeros_like(yaw)), dim=-1)), dim=-1)

    def _random_views(self, count: int) -> torch.Tensor:
        """``count`` random level views in the workspace, random heading."""
        lo, hi = (bound.cpu().double() for bound in self.env.workspace)
        position = lo + (hi - lo) * torch.rand(count, 3, generator=self.generator, dtype=torch.float64)
        yaw = (2 * torch.rand(count, generator=self.generator, dtype=torch.float64) - 1) * math.pi
        zeros = torch.zeros_like(yaw)
        return torch.cat((position, torch.stack((yaw, zeros, zeros), dim=-1)), dim=-1)

    def _candidates(self, b: int) -> torch.Tensor:
        geo = self.env.geometry
        n_roi, n_frontier, n_random = self.counts
        cells = torch.cat((self._frontier_targets("roi", b, n_roi), self._frontier_targets("occupied", b, n_frontier)))
        points = geo.cell_to_world(cells.double()) if cells.numel() else torch.zeros(0, 3, dtype=torch.float64)
        views = torch.cat((self._views_of(points), self._random_views(n_random)))
        dev = self.env.device
        owner = torch.full((len(views),), b, device=dev)
        allowed = self.env.move_allowed(views[:, :3].to(dev, self.env.pose.dtype), owner)
        return views[allowed.cpu()]

    def plan(self, rows: Sequence[int]) -> None:
        """Choose a new view for each env of ``rows`` (sets ``goal`` and the walk's budget)."""
        start = time.perf_counter()
        per_env = [self._candidates(b) for b in rows]
        views = torch.cat(per_env) if per_env else torch.zeros(0, 6, dtype=torch.float64)
        env_of = torch.cat([torch.full((len(v),), b, dtype=torch.long) for b, v in zip(rows, per_env, strict=True)])
        dev = self.env.device
        gains = self.view_gain(views.to(dev, self.env.pose.dtype), env_of.to(dev)).cpu().double()
        pose = self.env.pose.cpu().double()
        offset = 0
        for b, v in zip(rows, per_env, strict=True):
            if len(v) == 0:  # nowhere to go: stay and turn (the walk gives up and replans)
                self.goal[b] = pose[b]
                self.goal[b, 3] += math.pi / 2
                self.has_goal[b], self.budget[b] = True, 6
                continue
            gain = gains[offset : offset + len(v)]
            offset += len(v)
            cost = self._distance(pose[b].expand_as(v), v)
            utility = gain / gain.max().clamp(min=1.0) - self.cost_weight * cost
            best = int(utility.argmax())
            self.goal[b] = v[best]
            self.has_goal[b] = True
            self.budget[b] = int(2 * float(cost[best])) + 4
        self.planning_ms.append((time.perf_counter() - start) * 1e3)

    # ------------------------------------------------------------------ acting
    def act(self, tensordict: TensorDictBase) -> torch.Tensor:
        B = self.env.batch_size[0]
        # An action the env refused from this pose (the arm's inverse kinematics can refuse
        # what move_allowed lets through) is not tried again until the pose changes.
        collided = tensordict.get("collision", None)
        if collided is not None and self.last_action is not None:
            hit = collided.reshape(-1).cpu().bool()
            self.refused[~hit] = False
            self.refused[hit, self.last_action[hit]] = True
        for b in self.started(tensordict):
            self.has_goal[b] = False
            self.refused[b] = False
        self.has_goal &= self.budget > 0
        if not bool(self.has_goal.all()):
            self.plan(torch.nonzero(~self.has_goal).reshape(-1).tolist())
        rows = torch.arange(B)
        best, progress = self._best_moves(rows)
        # Reached the view, or no action gets closer: plan again and take the new walk's
        # first step; if even that gets nowhere, any allowed turn keeps the camera busy.
        stalled = torch.nonzero(progress < 0.25).reshape(-1)
        if stalled.numel():
            self.plan(stalled.tolist())
            again, moved = self._best_moves(stalled)
            turn = torch.randint(self.num_actions, (stalled.numel(),), generator=self.generator)
            best[stalled] = torch.where(moved >= 0.25, again, turn)
        self.budget -= 1
        self.last_action = best.clone()
        return best
