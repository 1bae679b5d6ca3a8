"""The agents' networks: input modules over the observations and the Q-network built from them."""

from vpp.models.modules import OModule, TModule, mlp
from vpp.models.qnet import NETWORK_MODULES, QNetwork, build_qnet

__all__ = ["NETWORK_MODULES", "OModule", "QNetwork", "TModule", "build_qnet", "mlp"]
