"""Learning agents: Double DQN with prioritized replay on TorchRL, and its training loop."""

from vpp.agents.dqn import DQNAgent, DQNConfig, with_epsilon

__all__ = ["DQNAgent", "DQNConfig", "with_epsilon"]
