"""Running experiments: the run config and its Hydra composition, the pipeline of one job
(load, infer, solve, measure, write), jobs with their status, in-process sweeps, user sequences,
stress variants, provenance and progress.
"""
