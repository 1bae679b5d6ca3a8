# An MLP over the observation map (my_modules.MapMLP) beside vpp's pose-history LSTM.
modules:
  map:
    _target_: my_modules.MapMLP
    hidden: 256
    out: 64
  t:
    fc: [64, 128]
    lstm_hidden: 96
    out: 64
head: [64]
