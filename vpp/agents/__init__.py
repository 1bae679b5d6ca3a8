"""Learning agents and baselines: Double DQN with prioritized replay on TorchRL, its
training loop, and the learning-free policies (random, perimeter, greedy gain, rvp)."""

from vpp.agents.baselines import BASELINES, GreedyGainPolicy, PerimeterPolicy, RandomPolicy, make_policy
from vpp.agents.dqn import ACTION_MASK_KEY, DQNAgent, DQNConfig, with_epsilon
from vpp.agents.sampling_planner import RoiSamplingPlanner

__all__ = [
    "ACTION_MASK_KEY",
    "BASELINES",
    "DQNAgent",
    "DQNConfig",
    "GreedyGainPolicy",
    "PerimeterPolicy",
    "RandomPolicy",
    "RoiSamplingPlanner",
    "make_policy",
    "with_epsilon",
]
