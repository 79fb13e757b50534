# mcmr run: one retargeting job. Every group holds one kind of setting; see README.
defaults:
  - sequence: high_five
  - skeleton: cmu_mb
  - mesh: default
  - stiffness: paper
  - solver: banded
  - method: db_ws
  - metrics: default
  - _self_
  - experiment: null   # experiment=paper_table1 etc.: one file per paper table or figure

# Where the motion files live: MCMR_DATA_DIR, else ./data (fill it with `mcmr data fetch`).
data_dir: ${oc.env:MCMR_DATA_DIR,data}

# A sweep run again into the same directory skips the jobs that completed (same overrides).
resume: false
# BLAS threads of every job, whichever launcher runs it (threadpoolctl). Fixed so that results do
# not depend on the launcher: bit-identical for one thread count on one machine (docs/method.md).
blas_threads: 1
# Set by the experiment files; recorded in every metrics.json.
experiment_name: null

timing:
  repeats: 1   # solves per job; reported times are the mean (the paper averaged 5-10 runs)

target:
  # One uniform scale per character (null: all 1.0), e.g. target.scales=[2.0,1.0].
  scales: null
  # Optional per-bone lengths in metres: {character_name: {bone (child joint): length}}.
  bone_lengths: null

hydra:
  run:
    dir: outputs/run/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    name: mcmr
    chdir: false
  callbacks:
    sweep_outcome:
      _target_: mcmr.hydra_callbacks.SweepOutcome
