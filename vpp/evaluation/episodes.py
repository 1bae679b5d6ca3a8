"""Run policies for whole episodes and record coverage after every step.

Every policy is run on an env built with the same arguments and seed, so all of them see
the same scenes from the same start poses (the reference evaluated its learned policy and
its baselines on different ones).

>>> import vpp
>>> tiny = {"world_size": [1.2, 1.2, 0.8], "resolution": 0.04, "num_plants": 1, "wall_margin": 0.1}
>>> curves = coverage_curves(lambda: vpp.make_env(num_envs=2, scene=tiny | {"plant_variants": 2}, seed=5), None, 4)
>>> curves["roi_observable"].shape  # (episodes, steps)
torch.Size([2, 4])
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torchrl.envs import EnvBase

from vpp.envs.p3d import COVERAGE_KEYS

__all__ = ["coverage_curves"]


def coverage_curves(make_env: Callable[[], EnvBase], policy: Callable | None, steps: int) -> dict[str, torch.Tensor]:
    """Coverage ``(episodes, steps)`` per coverage key, one episode per environment.

    Args:
        make_env: builds the (batched) env; called once, so its seed fixes the episodes.
        policy: a TensorDict module writing ``action`` (``None``: uniform random actions).
        steps: steps per episode (the env's time limit should be at least this).
    """
    env = make_env()
    with torch.no_grad():
        td = env.rollout(steps, policy=policy, break_when_any_done=False, auto_reset=True)
    out = {key: td["next", "coverage", key].squeeze(-1).cpu() for key in COVERAGE_KEYS}
    # A terminated episode keeps its final coverage for the rest of the budget.
    done = td["next", "done"].squeeze(-1).cpu()
    ended = torch.cumsum(done.long(), dim=1) > 0
    for key, value in out.items():
        first = torch.where(ended.any(1), ended.float().argmax(1), torch.full((value.shape[0],), value.shape[1] - 1))
        final = value[torch.arange(value.shape[0]), first]
        after = ended & (torch.arange(value.shape[1]) > first.unsqueeze(1))
        out[key] = torch.where(after, final.unsqueeze(1), value)
    return out
