"""Finished jobs on disk: the job-directory format (:mod:`~mcmr.runs.jobdir`), the only thing
the report, the 3D page, animations and export read."""
