"""TorchRL environments: the voxel-world P3D env, its action sets and scene sampling."""

from vpp.envs.actions import Action, ActionSet
from vpp.envs.p3d import COVERAGE_KEYS, P3DEnv
from vpp.envs.scenes import EpisodeScene, SceneSampler

__all__ = ["COVERAGE_KEYS", "Action", "ActionSet", "EpisodeScene", "P3DEnv", "SceneSampler"]
