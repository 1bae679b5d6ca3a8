"""Why a greedy learned policy loops: refused moves, and how little its Q-values tell them apart.

A refused move (out of the workspace, into a plant box) leaves the camera where it is and
earns nothing. With no collision penalty (the paper's reward) its true value is
``Q(s, refused) = gamma * V(s)``: only ``(1 - gamma) V(s)``, 1 % of the state's value,
below the best action's. A Q-network whose errors exceed that margin can rank a refused
move first; the state does not change, so the greedy policy picks it again and again.

Prints one JSON object for the checkpoint's greedy policy on ``--episodes`` evaluation
episodes (the scenes and starts of ``vpp-eval`` with the same seed):

- ``refused_share``: the share of steps whose move was refused;
- ``repeat_after_refused``: how often the step after a refused move repeats the same action;
- ``one_percent_of_q``: the median of ``(1 - gamma) * |max_a Q|`` over all steps, the margin
  a refused move should lose by;
- ``q_gap_median``: the median gap between the best and the second-best Q-value, and
  ``q_gap_below_margin``: the share of steps where that gap is below the 1 % margin;
- ``revisit_share``: the share of steps that end in a pose (position and angles) the
  episode has been in before, refused moves included: every kind of loop, also the ones
  an action mask does not stop (turning back and forth, a square walk);
- ``idle_share``: the share of steps that find no new cell at all;
- ``undo_share``: the share of steps that undo the step before (``backward`` after
  ``forward``, ``yaw_right`` after ``yaw_left``, the previous move not refused): two-step
  loops, the kind ``env.backtrack_mask`` forbids;
- ``max_q_idle`` and ``max_q_finding``: the median best Q-value on steps that find nothing
  and on those that find cells: a network that rates idling as highly as finding has not
  learned that the loop earns nothing;
- ``roi_coverage``: the final ROI coverage of the observable cells, mean over episodes.

``--action-mask`` evaluates the policy choosing only among the actions the env's
``action_mask`` allows (those that change the pose), as ``vpp-eval action_mask=true``;
``--backtrack-mask`` also removes the way back from that mask (``env.backtrack_mask=true``).

    python benchmarks/greedy_loops.py RUN_DIR/checkpoints/last.pt [--episodes 4] [--steps 400] [--action-mask]
        [--backtrack-mask]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from omegaconf import OmegaConf

from vpp.evaluate import learned_policy
from vpp.make import env_from_config


def _revisits(pose: torch.Tensor) -> torch.Tensor:
    """``(B, T)`` bool: the pose after step t equals one after an earlier step (or the start)."""
    position, angles = pose[..., :3], pose[..., 3:]
    near = (position[:, :, None] - position[:, None, :]).norm(dim=-1) < 1e-3
    turn = angles[:, :, None] - angles[:, None, :]
    near &= torch.atan2(turn.sin(), turn.cos()).abs().amax(-1) < 1e-3  # angles wrap at +-pi
    earlier = torch.ones(pose.shape[1], pose.shape[1], dtype=torch.bool).tril(-1)
    return (near & earlier).any(-1)[:, 1:]


def measure(
    checkpoint: Path, episodes: int, steps: int, seed: int, action_mask: bool = False, backtrack_mask: bool = False
) -> dict:
    cfg = OmegaConf.load(checkpoint.parent.parent / ".hydra" / "config.yaml")
    env = env_from_config(
        cfg, num_envs=episodes, max_steps=steps, scene_pool=None, seed=seed, backtrack_mask=backtrack_mask
    )
    inverse = torch.tensor([-1 if i is None else i for i in env.base_env.actions.inverse])
    policy = learned_policy(checkpoint, env, action_mask=action_mask)
    with torch.no_grad():
        td = env.rollout(steps, policy=policy, break_when_any_done=False)
    env.close()
    q = td["action_value"]  # (B, T, A)
    action = td["action"]
    action = action.argmax(-1) if action.shape == q.shape else action.reshape(q.shape[:2])
    refused = td["next", "collision"].reshape(q.shape[:2])
    repeat = (action[:, 1:] == action[:, :-1]) & refused[:, :-1]
    top2 = q.topk(2, dim=-1).values
    gap = top2[..., 0] - top2[..., 1]
    margin = (1 - float(cfg.agent.gamma)) * top2[..., 0].abs()
    # the start pose, then the pose after each step
    poses = torch.cat([td["pose"][:, :1], td["next", "pose"]], 1).double()
    new_cells = sum(td["next", k].reshape(q.shape[:2]) for k in ("new_roi", "new_occupied", "new_free"))
    undo = (action[:, 1:] == inverse[action[:, :-1]]) & ~refused[:, :-1]
    idle = new_cells == 0
    best = top2[..., 0]
    return {
        "checkpoint": str(checkpoint),
        "action_mask": action_mask,
        "backtrack_mask": backtrack_mask,
        "episodes": episodes,
        "steps": steps,
        "refused_share": round(float(refused.float().mean()), 3),
        "repeat_after_refused": round(float(repeat.sum() / refused[:, :-1].sum().clamp(min=1)), 3),
        "one_percent_of_q": round(float(margin.median()), 4),
        "q_gap_median": round(float(gap.median()), 4),
        "q_gap_below_margin": round(float((gap < margin).float().mean()), 3),
        "revisit_share": round(float(_revisits(poses).float().mean()), 3),
        "idle_share": round(float(idle.float().mean()), 3),
        "undo_share": round(float(undo.float().mean()), 3),
        "max_q_idle": round(float(best[idle].median()), 2) if idle.any() else None,
        "max_q_finding": round(float(best[~idle].median()), 2) if (~idle).any() else None,
        "roi_coverage": round(float(td["next", "coverage", "roi_observable"][:, -1].mean()), 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--action-mask", action="store_true", help="act only among actions that change the pose")
    parser.add_argument("--backtrack-mask", action="store_true", help="and not the one that undoes the last move")
    args = parser.parse_args()
    found = measure(args.checkpoint, args.episodes, args.steps, args.seed, args.action_mask, args.backtrack_mask)
    print(json.dumps(found))


if __name__ == "__main__":
    main()
