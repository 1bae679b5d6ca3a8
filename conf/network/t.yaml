# T only (ablation): the pose-history LSTM, no observation map.
# Plain data for vpp.models.build_qnet(modules, input_shapes, num_actions, head=head).
modules:
  t:
    fc: [64, 128]
    lstm_hidden: 96
    out: 64
head: [64]
