"""TorchRL environments: the voxel-world P3D env, its action sets and scene sampling.

The robot-arm env (:mod:`vpp.envs.arm`, on PyBullet: :mod:`vpp.envs.arm_sim`) is not
imported here, so that ``import vpp.envs`` does not load PyBullet; use
:func:`vpp.make_arm_env` or ``from vpp.envs.arm import ArmEnv``.
"""

from vpp.envs.actions import Action, ActionSet
from vpp.envs.p3d import COVERAGE_KEYS, P3DEnv
from vpp.envs.scenes import EpisodeScene, SceneSampler

__all__ = ["COVERAGE_KEYS", "Action", "ActionSet", "EpisodeScene", "P3DEnv", "SceneSampler"]
