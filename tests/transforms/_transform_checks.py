"""TorchRL's per-transform checklist, for vpp's transforms on the P3D env.

TorchRL tests every one of its transforms against one list of checks, the abstract
``TransformBase`` of its ``test/transforms/_transforms_common.py``: the transform alone on
a base env, a batched env of transformed envs and a transformed batched env (serial and
parallel), on a TensorDict by hand with no env, inside a ``Compose``, on a real env's
reset and step, before a model, in a replay buffer, and its inverse.

:class:`TransformChecks` is that list over :class:`~vpp.envs.P3DEnv` in a tiny world. A
test class per transform subclasses it and says how to build the transform
(:meth:`~TransformChecks.make_transform`, plus :meth:`~TransformChecks.before` for what it
reads that the base env does not write). The env-spec checks (``check_env_specs``) then
come for free; the checks that depend on what the transform computes the class writes
itself. A check that does not apply goes in ``not_applicable`` with a one-line reason and
is reported as skipped with it; a check neither written nor declared fails, so no check is
left out silently.
"""

from __future__ import annotations

import sys
from functools import lru_cache, partial
from typing import ClassVar

import pytest
import torch
from torchrl.envs import Compose, InitTracker, ParallelEnv, RewardSum, SerialEnv, StepCounter, Transform, TransformedEnv
from torchrl.envs.utils import check_env_specs

from vpp.envs import P3DEnv
from vpp.scene import SceneConfig
from vpp.world import GridGeometry

#: A tiny world (30 x 30 x 20 cells): a reset and a step take milliseconds.
TINY = SceneConfig(world_size=(1.5, 1.5, 1.0), resolution=0.05, num_plants=1)

#: TorchRL's checklist (its ``TransformBase``), plus the Compose-inside-an-env check.
CHECKS = (
    "test_single_trans_env_check",
    "test_compose_trans_env_check",
    "test_serial_trans_env_check",
    "test_parallel_trans_env_check",
    "test_trans_serial_env_check",
    "test_trans_parallel_env_check",
    "test_transform_no_env",
    "test_transform_compose",
    "test_transform_env",
    "test_transform_model",
    "test_transform_rb",
    "test_transform_inverse",
)

#: Why most transforms skip the ParallelEnv checks: each starts worker processes, so the suite runs two.
PARALLEL_ONCE = (
    "ParallelEnv is checked once per way of batching in this suite, inside the workers for ObservationMap and "
    "outside them for PoseHistory; the SerialEnv checks batch this transform the same way"
)


def base_env(num_envs: int = 2, seed: int = 0, **kwargs) -> P3DEnv:
    """The P3D env in the tiny world (module-level, so batched envs' workers can pickle it)."""
    return P3DEnv(num_envs=num_envs, scene=TINY, seed=seed, **kwargs)


@lru_cache(maxsize=1)
def geometry() -> GridGeometry:
    """The tiny world's grid, for transforms built outside an env."""
    return base_env(1).geometry


def transformed_env(checks: type[TransformChecks], num_envs: int = 1, seed: int = 0) -> TransformedEnv:
    """A base env with ``checks``' transform and what it needs before it (a worker factory)."""
    base = base_env(num_envs, seed)
    return TransformedEnv(base, checks.with_prerequisites(base.geometry))


def parallel_env(num_workers: int, create_env_fn) -> ParallelEnv:
    """TorchRL's ``ParallelEnv``, forking its workers where that is safe (as TorchRL's own
    tests do: ``maybe_fork_ParallelEnv``); a spawned worker imports everything again."""
    fork = sys.platform.startswith("linux") and not torch.cuda.is_initialized()
    return ParallelEnv(num_workers, create_env_fn, mp_start_method="fork" if fork else None)


def _check_and_close(env) -> None:
    try:
        check_env_specs(env)
    finally:
        env.close()


class TransformChecks:
    """TorchRL's ``TransformBase`` checklist; subclass it as ``Test<Transform>Checks``."""

    #: Check name (from :data:`CHECKS`) -> the one-line reason it does not apply.
    not_applicable: ClassVar[dict[str, str]] = {}

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        unknown = set(cls.not_applicable) - set(CHECKS)
        if unknown:
            raise TypeError(f"{cls.__name__}.not_applicable names no check: {sorted(unknown)}")
        both = [name for name in cls.not_applicable if getattr(cls, name) is not getattr(TransformChecks, name)]
        if both:
            raise TypeError(f"{cls.__name__} both writes and declares not applicable: {both}")

    # ------------------------------------------------------------ what a subclass says
    @classmethod
    def make_transform(cls, geometry: GridGeometry) -> Transform:
        """A fresh transform under test, for an env on ``geometry``."""
        raise NotImplementedError(f"{cls.__name__} must say how to build its transform")

    @classmethod
    def before(cls, geometry: GridGeometry) -> list[Transform]:
        """What the transform reads that the base env does not write (none by default)."""
        return []

    @classmethod
    def companions(cls, geometry: GridGeometry) -> list[Transform]:
        """What the Compose check puts after it: TorchRL's episode bookkeeping, as ``make_env`` does."""
        return [StepCounter(max_steps=2), RewardSum(), InitTracker()]

    @classmethod
    def with_prerequisites(cls, geometry: GridGeometry) -> Transform:
        """The transform, after what it needs (alone where it needs nothing)."""
        before = cls.before(geometry)
        transform = cls.make_transform(geometry)
        return Compose(*before, transform) if before else transform

    # ------------------------------------------------------------ bookkeeping
    def _skip_if_not_applicable(self, check: str) -> None:
        reason = self.not_applicable.get(check)
        if reason is not None:
            pytest.skip(f"not applicable: {reason}")

    def _written_by_the_subclass(self, check: str) -> None:
        self._skip_if_not_applicable(check)
        raise NotImplementedError(
            f"{type(self).__name__}: write {check} or give the reason it does not apply in not_applicable"
        )

    # ------------------------------------------------------------ env-spec checks (generic)
    def test_single_trans_env_check(self):
        """``check_env_specs`` on ``TransformedEnv(P3DEnv(2), transform)``."""
        self._skip_if_not_applicable("test_single_trans_env_check")
        check_env_specs(transformed_env(type(self), num_envs=2))

    def test_compose_trans_env_check(self):
        """``check_env_specs`` with the transform inside a ``Compose`` of TorchRL transforms."""
        self._skip_if_not_applicable("test_compose_trans_env_check")
        base = base_env(2)
        g = base.geometry
        check_env_specs(TransformedEnv(base, Compose(*self.before(g), self.make_transform(g), *self.companions(g))))

    def test_serial_trans_env_check(self):
        """``SerialEnv(2, lambda: TransformedEnv(P3DEnv(1), transform))``."""
        self._skip_if_not_applicable("test_serial_trans_env_check")
        _check_and_close(SerialEnv(2, partial(transformed_env, type(self))))

    def test_parallel_trans_env_check(self):
        """``ParallelEnv(2, lambda: TransformedEnv(P3DEnv(1), transform))``."""
        self._skip_if_not_applicable("test_parallel_trans_env_check")
        _check_and_close(parallel_env(2, partial(transformed_env, type(self))))

    def test_trans_serial_env_check(self):
        """``TransformedEnv(SerialEnv(2, lambda: P3DEnv(1)), transform)``: batch ``(2, 1)``."""
        self._skip_if_not_applicable("test_trans_serial_env_check")
        _check_and_close(TransformedEnv(SerialEnv(2, partial(base_env, 1)), self.with_prerequisites(geometry())))

    def test_trans_parallel_env_check(self):
        """``TransformedEnv(ParallelEnv(2, lambda: P3DEnv(1)), transform)``: batch ``(2, 1)``."""
        self._skip_if_not_applicable("test_trans_parallel_env_check")
        _check_and_close(TransformedEnv(parallel_env(2, partial(base_env, 1)), self.with_prerequisites(geometry())))

    # ------------------------------------------------------------ what the transform computes
    def test_transform_no_env(self):
        """The transform called by hand on a TensorDict, no env."""
        self._written_by_the_subclass("test_transform_no_env")

    def test_transform_compose(self):
        """The same, inside a ``Compose`` with another transform."""
        self._written_by_the_subclass("test_transform_compose")

    def test_transform_env(self):
        """On a real env: what a reset writes, and what a step writes."""
        self._written_by_the_subclass("test_transform_env")

    def test_transform_model(self):
        """Before an ``nn.Module`` that reads its output."""
        self._written_by_the_subclass("test_transform_model")

    def test_transform_rb(self):
        """As a replay buffer's transform, on sampled data."""
        self._written_by_the_subclass("test_transform_rb")

    def test_transform_inverse(self):
        """Its inverse (``inv``), on what goes into the env."""
        self._written_by_the_subclass("test_transform_inverse")
