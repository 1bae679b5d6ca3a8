"""The reward as a weighted sum of named terms, declared in config.

A *term* is a function of the step's output tensordict that returns one value per
environment, ``(B, 1)``. :class:`ExplorationReward` adds ``weight * term`` over the terms
it is given and writes the sum (times ``scale``) as ``reward``, and each weighted term
under ``reward_terms/<name>`` for logging. The built-in terms read what the env and the
:class:`~vpp.transforms.visit_map.VisitMap` write:

=============  =====================================================
name            value
=============  =====================================================
``roi``         newly found ROI cells (the paper's ``N_roi``)
``occupied``    newly found occupied cells (``N_occ``)
``free``        newly found free cells
``visit``       newly visited coverage blocks (``N_visit``)
``collision``   1 where the move was refused (give it a negative weight)
``step``        1 every step (a negative weight is a cost per step)
``time``        simulated seconds the step's action took (``move_time``; envs with a
                clock: a negative weight is a cost per second of motion)
=============  =====================================================

The paper's reward, ``R = 200 N_roi + 1 N_occ + 100 N_visit``, is
``ExplorationReward({"roi": 200, "occupied": 1, "visit": 100})``. A new term is one
function: register it with :func:`reward_term`, or name it by import path in the config
(``{"weight": 2.0, "fn": "mypackage.rewards:closeness"}``).

>>> import torch
>>> from tensordict import TensorDict
>>> reward = ExplorationReward({"roi": 200.0, "step": -1.0})
>>> td = TensorDict({"new_roi": torch.tensor([[0], [3]])}, batch_size=[2])
>>> reward(td)["reward"].squeeze(-1).tolist()
[-1.0, 599.0]
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform

from vpp.envs.keys import KEYS

__all__ = ["REWARD_TERMS", "ExplorationReward", "RewardTerm", "reward_term"]

#: A reward term: the step's tensordict in, ``(B, 1)`` values out.
RewardTerm = Callable[[TensorDictBase], torch.Tensor]

#: The registered terms, by name.
REWARD_TERMS: dict[str, RewardTerm] = {}


def reward_term(name: str) -> Callable[[RewardTerm], RewardTerm]:
    """Register a function as the reward term ``name`` (a decorator)."""

    def register(fn: RewardTerm) -> RewardTerm:
        REWARD_TERMS[name] = fn
        return fn

    return register


def _key(key: str) -> RewardTerm:
    return lambda td: td.get(key)


for _name, _entry in {
    "roi": KEYS.new_roi,
    "occupied": KEYS.new_occupied,
    "free": KEYS.new_free,
    "visit": "new_visits",  # VisitMap's output, not the env's
    "collision": KEYS.collision,
    "time": KEYS.move_time,
}.items():
    reward_term(_name)(_key(_entry))


@reward_term("step")
def _step_term(td: TensorDictBase) -> torch.Tensor:
    return torch.ones(*td.batch_size, 1, device=td.device)


def _resolve(name: str, fn: str | RewardTerm | None) -> RewardTerm:
    if callable(fn):
        return fn
    if fn is None:
        if name not in REWARD_TERMS:
            raise ValueError(
                f"unknown reward term {name!r}: known terms are {sorted(REWARD_TERMS)}; "
                "give a new one an 'fn' (import path 'module:function')"
            )
        return REWARD_TERMS[name]
    module, _, attr = fn.rpartition(":") if ":" in fn else fn.rpartition(".")
    try:
        found = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError, ValueError) as error:
        raise ValueError(f"reward term {name!r}: cannot import fn {fn!r} ({error})") from error
    if not callable(found):
        raise ValueError(f"reward term {name!r}: fn {fn!r} is not callable")
    return found


class ExplorationReward(Transform):
    """Writes ``reward = scale * sum(weight * term)`` over the configured terms.

    Args:
        terms: per name, a weight, or a mapping with ``weight`` and optionally ``fn``
            (a callable or an import path ``"module:function"``; default: the registered
            term of that name).
        scale: multiplies the sum (keeps large paper weights in a learner's range).
        out_key: where the reward goes.
        terms_key: where the weighted terms go (one ``(B, 1)`` entry per name).
    """

    def __init__(
        self,
        terms: Mapping[str, float | Mapping[str, Any]],
        scale: float = 1.0,
        out_key: str = "reward",
        terms_key: str = "reward_terms",
    ) -> None:
        if not terms:
            raise ValueError("ExplorationReward needs at least one term")
        super().__init__(in_keys=[], out_keys=[out_key])
        self.weights: dict[str, float] = {}
        self._fns: dict[str, RewardTerm] = {}
        for name, spec in terms.items():
            if isinstance(spec, Mapping):
                unknown = set(spec) - {"weight", "fn"}
                if unknown or "weight" not in spec:
                    expected = "'weight' and optional 'fn'"
                    raise ValueError(f"reward term {name!r}: expected keys {expected}, got {dict(spec)}")
                weight, fn = spec["weight"], spec.get("fn")
            else:
                weight, fn = spec, None
            self.weights[name] = float(weight)
            self._fns[name] = _resolve(name, fn)
        self.scale = float(scale)
        self.terms_key = terms_key

    def _weighted(self, td: TensorDictBase) -> dict[str, torch.Tensor]:
        out = {}
        for name, fn in self._fns.items():
            value = fn(td)
            shape = (*td.batch_size, 1)
            if tuple(value.shape) != shape:
                raise ValueError(f"reward term {name!r} returned shape {tuple(value.shape)}, expected {shape}")
            out[name] = self.weights[name] * value.to(torch.float32)
        return out

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        weighted = self._weighted(next_tensordict)
        total = torch.stack(list(weighted.values())).sum(0) * self.scale
        next_tensordict.set(self.out_keys[0], total)
        for name, value in weighted.items():
            next_tensordict.set((self.terms_key, name), value)
        return next_tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Called on its own (outside an env): the reward of one step's outputs."""
        return self._call(tensordict)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        shape = (*tensordict_reset.batch_size, 1)
        for name in self._fns:
            tensordict_reset.set((self.terms_key, name), torch.zeros(shape, device=tensordict_reset.device))
        return tensordict_reset

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape, device = observation_spec.shape, observation_spec.device
        observation_spec[self.terms_key] = Composite(
            {name: Unbounded(shape=(*shape, 1), dtype=torch.float32, device=device) for name in self._fns},
            shape=shape,
        )
        return observation_spec
