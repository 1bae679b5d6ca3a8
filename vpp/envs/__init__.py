"""TorchRL environments: the voxel-world P3D env, its action sets and scene sampling.

Both envs derive from :class:`~vpp.envs.base.ViewPlanningEnvBase` (specs, outputs and
coverage in one place) and satisfy :class:`~vpp.envs.base.ViewPlanningEnv`, the protocol
planners read; their output names are :data:`KEYS`. The robot-arm env
(:mod:`vpp.envs.arm`, on PyBullet: :mod:`vpp.envs.arm_sim`) is not imported here, so that
``import vpp.envs`` does not load PyBullet; use :func:`vpp.make_arm_env` or
``from vpp.envs.arm import ArmEnv``.
"""

from vpp.envs.actions import Action, ActionSet
from vpp.envs.base import TargetCells, ViewPlanningEnv, ViewPlanningEnvBase
from vpp.envs.keys import COVERAGE_KEYS, KEYS, EnvKeys
from vpp.envs.p3d import P3DEnv
from vpp.envs.scenes import EpisodeScene, SceneSampler

__all__ = [
    "COVERAGE_KEYS",
    "KEYS",
    "Action",
    "ActionSet",
    "EnvKeys",
    "EpisodeScene",
    "P3DEnv",
    "SceneSampler",
    "TargetCells",
    "ViewPlanningEnv",
    "ViewPlanningEnvBase",
]
