# Sweep jobs as SLURM jobs through submitit (pip install "vpp[slurm]").
#   vpp-train -m hydra/launcher=slurm hydra.launcher.partition=gpu device=cuda seed=0,1,2
# Every key of Hydra's submitit_slurm launcher can be overridden on the command line.
defaults:
  - submitit_slurm
timeout_min: 720
cpus_per_task: 8
gpus_per_node: 1
tasks_per_node: 1
mem_gb: 64
nodes: 1
partition: null
