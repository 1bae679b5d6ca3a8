"""Build the Q-network of my_conf/network/mlp_t.yaml and run it on an env's observations."""

from pathlib import Path

import yaml
from tensordict.nn import TensorDictModule

import vpp
from vpp.models import build_qnet

network = yaml.safe_load(Path("my_conf/network/mlp_t.yaml").read_text())
small = {"world_size": [1.5, 1.5, 1.0], "resolution": 0.05, "num_plants": 1, "wall_margin": 0.1}
env = vpp.make_env(num_envs=2, scene=small)
td = env.reset()
shapes = {key: tuple(td[key].shape[1:]) for key in ("observation_map", "pose_history")}
qnet = build_qnet(network["modules"], shapes, num_actions=10, head=network["head"])
print("inputs:", qnet.in_keys, "parameters:", sum(p.numel() for p in qnet.parameters()))
values = TensorDictModule(qnet, in_keys=qnet.in_keys, out_keys=["action_value"])(td)["action_value"]
assert values.shape == (2, 10), values.shape
print("Q-values of the first env:", values[0].detach().numpy().round(3))
