"""Tutorial 7: vpp's environment in another RL library, through the gymnasium adapter.

``import vpp`` registers ``"vpp/P3D-v0"``: one P3D environment behind gymnasium's
``reset``/``step``, whose keyword arguments go to ``vpp.make_env``. Its observations are a
``Dict`` of the two network inputs (``observation_map`` and ``pose_history``), its actions
the ten discrete moves, its reward the paper's. Here Stable-Baselines3's DQN learns on it,
with vpp's own observation-map and pose-history modules as SB3's feature extractor.
"""

import os
import warnings

import gymnasium
import numpy as np
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

import vpp  # noqa: F401  (registers vpp/P3D-v0)
from vpp.models import OModule, TModule


class VppFeatures(BaseFeaturesExtractor):
    """The paper's O and T modules (vpp.models) side by side, as an SB3 feature extractor."""

    def __init__(self, observation_space: gymnasium.spaces.Dict) -> None:
        o = OModule(observation_space["observation_map"].shape)  # the reference's sizes
        t = TModule(observation_space["pose_history"].shape)
        super().__init__(observation_space, features_dim=o.out_features + t.out_features)
        self.o, self.t = o, t

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        return torch.cat([self.o(obs["observation_map"]), self.t(obs["pose_history"])], dim=-1)


SMOKE = os.environ.get("VPP_TUTORIAL_SMOKE") == "1"  # the test suite: a few hundred steps
small = {"world_size": [2.0, 2.0, 1.0], "resolution": 0.04, "num_plants": 2, "wall_margin": 0.1}
reward = {"terms": {"roi": 200.0, "occupied": 1.0, "visit": 100.0}, "scale": 0.001}  # the paper's, scaled
env = gymnasium.make("vpp/P3D-v0", scene=small, reward=reward, max_steps=100, scene_pool=8)
with warnings.catch_warnings():  # its advice on images is for SB3's own CNN, not used here
    warnings.simplefilter("ignore", UserWarning)
    check_env(env.unwrapped)  # SB3's own check of the spaces and the API

model = DQN(
    "MultiInputPolicy",  # Dict observations
    env,
    policy_kwargs={"features_extractor_class": VppFeatures, "net_arch": [64]},  # the paper's head
    learning_rate=1e-4,
    buffer_size=20_000,
    learning_starts=100,
    batch_size=32,
    gamma=0.99,
    exploration_fraction=0.5,
    seed=0,
    verbose=0,
)
model.learn(total_timesteps=300 if SMOKE else 50_000)


def episode_coverage(policy, seed: int) -> float:
    """Final ROI coverage (of the observable cells) of one episode."""
    obs, info = env.reset(seed=seed)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
    return float(info["coverage_roi_observable"])


rng = np.random.default_rng(0)
seeds = range(1 if SMOKE else 10)
learned = [episode_coverage(lambda obs: int(model.predict(obs, deterministic=True)[0]), s) for s in seeds]
random = [episode_coverage(lambda obs: int(rng.integers(10)), s) for s in seeds]
print(f"ROI coverage after 100 steps: SB3 DQN {np.mean(learned):.3f}, random {np.mean(random):.3f}")
model.save("sb3_dqn_p3d")  # SB3's own format; DQN.load("sb3_dqn_p3d", env=env) reads it back
