# Sweeps that outgrow one machine: one SLURM job per sweep job, through hydra-submitit-launcher
# (pip install -e ".[cluster]"). Use: mcmr run -m hydra/launcher=slurm experiment=scale_sweep
#   hydra.launcher.partition=<yours>   (every submitit_slurm key can be overridden this way)
defaults:
  - submitit_slurm

timeout_min: 60
cpus_per_task: 2
mem_gb: 8
tasks_per_node: 1
nodes: 1
partition: null
array_parallelism: 64
