# mcmr run: one retargeting job. Every group holds one kind of setting; see README.
defaults:
  - sequence: high_five
  - skeleton: cmu_mb
  - mesh: default
  - stiffness: paper
  - solver: auto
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

# What one job may read and solve (mcmr.core.limits.Limits; docs/robustness.md). Above memory_gb the
# full solve is replaced by the windowed one, with a warning.
limits:
  max_file_mb: 64      # largest motion file read, MiB
  max_joints: 1000     # joints in one file's hierarchy
  max_frames: 100000   # frames in one file (after resampling) and sequence.loop_to
  max_fps: 1000        # file and sequence frame rate
  memory_gb: 4.0       # estimated memory of one full solve, GiB

timing:
  repeats: 1   # solves per job; reported times are the mean (the paper averaged 5-10 runs)

target:
  # One uniform scale per character (null: all 1.0), e.g. target.scales=[2.0,1.0].
  scales: null
  # Optional per-bone lengths in metres: {character_name: {bone (child joint): length}}.
  bone_lengths: null

hydra:
  # The user's own configs (mcmr sequence add; mcmr.experiments.compose.register_resolvers);
  # hydra.searchpath=[file://DIR,...] replaces it.
  searchpath:
    - file://${mcmr_user_conf:}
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
      _target_: mcmr.experiments.hydra_callbacks.SweepOutcome
