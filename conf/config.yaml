# mcmr run: one retargeting job. Every group holds one kind of setting; see README.
defaults:
  - mcmr_schema   # mcmr.experiments.config.RunConfig: every default not stated below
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

# Every other top-level setting is the schema's (mcmr.experiments.config.RunConfig): resume
# (false; true: a sweep run again into its directory skips the jobs that completed with the
# same overrides), blas_threads (1: results do
# not depend on the launcher, docs/method.md), limits (mcmr.core.limits.Limits: file size,
# joints, frames, fps, memory_gb; docs/robustness.md), timing.repeats, target.scales and
# target.bone_lengths (null: every character at 1.0), experiment_name (set by the experiment
# files; recorded in every metrics.json).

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
