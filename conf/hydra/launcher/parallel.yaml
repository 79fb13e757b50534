# Parallel jobs on this machine with hydra-joblib-launcher (pip install -e ".[parallel]").
# Use: mcmr run -m hydra/launcher=parallel ...   Timings of parallel jobs compete for the cores:
# use the basic launcher for timing tables.
defaults:
  - joblib

n_jobs: 2
