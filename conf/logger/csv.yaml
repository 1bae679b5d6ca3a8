# TorchRL's CSV logger: <run dir>/train/scalars/<metric>.csv
type: csv
