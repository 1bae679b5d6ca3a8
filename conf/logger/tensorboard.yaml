# TensorBoard event files through TorchRL's logger: tensorboard --logdir <run dir>
type: tensorboard
