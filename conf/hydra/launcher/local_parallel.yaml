# Sweep jobs in parallel on this machine (Hydra's joblib launcher; installed with vpp).
#   vpp-train -m hydra/launcher=local_parallel reward=paper,roi_only seed=0,1
# Each job already uses the machine's cores for ray casting and the network, so keep
# n_jobs small on a small machine.
defaults:
  - joblib
n_jobs: 2
