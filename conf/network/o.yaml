# O only (ablation): the observation-map convolutions, no pose history.
# Plain data for vpp.models.build_qnet(modules, input_shapes, num_actions, head=head).
modules:
  o:
    conv_channels: [36, 48]
    kernel_size: 4
    stride: 2
    padding: 1
    fc: [512, 256, 64]
    circular_azimuth: true
head: [64]
