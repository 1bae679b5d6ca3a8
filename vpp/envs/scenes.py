"""Which scene an episode plays in, and what is measured on it.

A :class:`SceneSampler` turns the env's random stream into scenes: a fresh random layout
per episode (the default, as the paper trains), one fixed scene for every episode (the
paper's greenhouse case), or a pool of ``scene_pool`` layouts drawn again and again (the
same variety over a long run at a fraction of the cost). Each drawn scene comes as an
:class:`EpisodeScene`: the true labels, the plant collision boxes and the coverage
targets, of all cells and of the observable ones.

The observable cells (:func:`vpp.sensor.observability.observable_cells`) take 0.3-0.5 s
for the default world (``benchmarks/observability.py``), more than building the scene itself (10 to 200 ms), so the
sampler keeps them for the last ``cache_size`` scene seeds as compact index lists, not as
grids; a scene drawn again costs only its rebuild.

>>> from vpp.scene import SceneConfig
>>> sampler = SceneSampler(SceneConfig(world_size=(1.5, 1.5, 1.0), resolution=0.05, num_plants=1), fixed_seed=3)
>>> a = sampler.draw(torch.Generator().manual_seed(0))
>>> b = sampler.draw(torch.Generator().manual_seed(1))
>>> a.seed == b.seed == 3
True
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field

import torch

from vpp.scene.layout import Scene, SceneConfig, make_scene
from vpp.sensor.observability import ObservabilityConfig, observable_cells
from vpp.world.labels import Label

__all__ = ["EpisodeScene", "SceneSampler"]

_SEED_RANGE = 2**31 - 1
#: Coverage targets per (scene config, seed, observability config), shared by every
#: sampler of the process (an evaluation builds one env per policy on the same scenes).
_TARGETS: OrderedDict[tuple, tuple[torch.Tensor, ...]] = OrderedDict()


@dataclass
class EpisodeScene:
    """One drawn scene with what an episode in it needs (small: no grids are kept).

    Attributes:
        seed: the scene seed (``make_scene(config, seed)`` rebuilds it).
        config: the scene config it was built with.
        plants, fruits: the placed plants and their fruits (world metres).
        collision_boxes: ``(P, 2, 3)`` plant boxes.
        roi, occupied: flat indices of the true ROI and occupied (not ROI) cells.
        roi_is_observable, occupied_is_observable: per such cell, whether some camera pose
            can see it (``roi_observable`` and ``occupied_observable`` list those cells).
    """

    seed: int
    config: SceneConfig
    plants: list
    fruits: list
    collision_boxes: torch.Tensor
    roi: torch.Tensor
    occupied: torch.Tensor
    roi_is_observable: torch.Tensor
    occupied_is_observable: torch.Tensor
    _scene: Scene | None = field(default=None, repr=False)

    @property
    def roi_observable(self) -> torch.Tensor:
        """Flat indices of the true ROI cells some camera pose can see."""
        return self.roi[self.roi_is_observable]

    @property
    def occupied_observable(self) -> torch.Tensor:
        """Flat indices of the true occupied cells some camera pose can see."""
        return self.occupied[self.occupied_is_observable]

    @property
    def scene(self) -> Scene:
        """The full scene with its ground-truth grid: kept from the draw until
        :meth:`release`, rebuilt from the seed after that (10 to 200 ms)."""
        return self._scene if self._scene is not None else make_scene(self.config, self.seed)

    def release(self) -> None:
        """Drop the ground-truth grid (an environment keeps its own copy in the belief)."""
        self._scene = None


class SceneSampler:
    """Draws scenes for episodes.

    Args:
        config: how scenes are built.
        fixed_seed: if given, every draw is this one scene.
        pool: if given (and no ``fixed_seed``), draws come from the seeds ``pool_base ..
            pool_base + pool - 1``; otherwise each draw is a fresh random seed.
        pool_base: first seed of the pool.
        observability: how observable cells are found (its ``max_range`` should be the
            camera's).
        cache_size: scenes whose observable cells are kept (a process-wide cache of index
            lists, a few hundred kB per scene).
    """

    def __init__(
        self,
        config: SceneConfig,
        fixed_seed: int | None = None,
        pool: int | None = None,
        pool_base: int = 0,
        observability: ObservabilityConfig | None = None,
        cache_size: int = 256,
    ) -> None:
        if pool is not None and pool < 1:
            raise ValueError(f"scene_pool must be >= 1 or None, got {pool!r}")
        self.config = config
        self.fixed_seed = fixed_seed
        self.pool = pool
        self.pool_base = int(pool_base)
        self.observability = observability or ObservabilityConfig()
        self.cache_size = int(cache_size)
        self._last: Scene | None = None

    def next_seed(self, generator: torch.Generator) -> int:
        """The seed of the next scene, drawn from ``generator``."""
        if self.fixed_seed is not None:
            return int(self.fixed_seed)
        if self.pool is not None:
            return self.pool_base + int(torch.randint(self.pool, (1,), generator=generator))
        return int(torch.randint(_SEED_RANGE, (1,), generator=generator))

    def draw(self, generator: torch.Generator) -> EpisodeScene:
        """The next episode's scene."""
        return self.build(self.next_seed(generator))

    def build(self, seed: int) -> EpisodeScene:
        """The scene of ``seed`` with its coverage targets (cached per seed)."""
        if self._last is not None and self._last.seed == seed:
            scene = self._last
        else:
            scene = make_scene(self.config, seed)
            if self.fixed_seed is not None:
                self._last = scene  # a fixed scene is built once
        key = (self.config, seed, self.observability)
        if key in _TARGETS:
            _TARGETS.move_to_end(key)
            targets = _TARGETS[key]
        else:
            targets = self._compute_targets(scene)
            _TARGETS[key] = targets
            while len(_TARGETS) > self.cache_size:
                _TARGETS.popitem(last=False)
        return EpisodeScene(
            seed, self.config, scene.plants, scene.fruits, scene.collision_boxes, *targets, _scene=scene
        )

    def _compute_targets(self, scene: Scene) -> tuple[torch.Tensor, ...]:
        labels = scene.ground_truth.labels.reshape(-1)
        observable = observable_cells(scene, self.observability, use_cache=False).reshape(-1)
        roi = torch.nonzero(labels == Label.ROI).squeeze(-1)
        occupied = torch.nonzero(labels == Label.OCCUPIED).squeeze(-1)
        return roi, occupied, observable[roi], observable[occupied]
