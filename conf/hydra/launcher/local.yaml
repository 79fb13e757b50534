# The submitit launcher run on this machine (one process per job): a way to test the cluster
# path without a cluster. Use: mcmr run -m hydra/launcher=local ...
defaults:
  - submitit_local

timeout_min: 60
cpus_per_task: 1
mem_gb: 4
