# Weights & Biases through TorchRL's logger; offline (no network) unless you set offline: false.
type: wandb
offline: true
project: vpp
