"""Learning agents: Double DQN with prioritized replay on TorchRL, and its training loop."""

from vpp.agents.dqn import DQNAgent, DQNConfig

__all__ = ["DQNAgent", "DQNConfig"]
