"""Hydra callbacks (registered in ``conf/config.yaml``).

:class:`SweepOutcome` holds the sweep folder's lock (:mod:`mcmr.io.locks`) from the start of a
multirun to its end, so that a second ``mcmr run -m`` on the same folder is refused before it
runs anything; once the sweep ends it counts the jobs' ``status.json`` files, prints the count,
and exits with status 1 when any job failed or did not finish, whichever launcher ran the jobs
(the joblib and submitit launchers run them in other processes).
"""

from __future__ import annotations

import sys
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from mcmr.runs.jobdir import STATUS_JSON, read_status

_PROGRESS: list = []
"""This process's multirun progress (:class:`mcmr.experiments.progress.Progress`), if its jobs
run here (the basic launcher); other launchers' workers have none."""

_HELD = ExitStack()
"""The sweep lock of this process's multirun; module state, not the callback's, since launchers
pickle the callback to send it to their workers (a lock cannot be pickled)."""


def sweep_counts(sweep_dir: str | Path) -> dict[str, int]:
    """Jobs of a sweep folder by status: ok, failed, incomplete (running, killed, unreadable)."""
    counts = {"ok": 0, "failed": 0, "incomplete": 0}
    for f in Path(sweep_dir).rglob(STATUS_JSON):
        status = (read_status(f.parent) or {}).get("status")
        counts[status if status in ("ok", "failed") else "incomplete"] += 1
    return counts


class SweepOutcome(Callback):
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        from mcmr.io.locks import BusyError, folder_lock

        _HELD.close()  # a multirun of this process that raised before its end
        try:
            _HELD.enter_context(folder_lock(config.hydra.sweep.dir, "sweep (mcmr run -m)"))
        except BusyError as e:  # SystemExit: Hydra prints a traceback for an Exception
            print(f"mcmr run: error: {e}", file=sys.stderr)
            raise SystemExit(1) from None
        _PROGRESS.clear()
        try:
            from omegaconf import OmegaConf

            from mcmr.experiments.progress import Progress
            from mcmr.experiments.sweep import count_jobs

            params = config.hydra.sweeper.get("params")
            params = OmegaConf.to_container(params) if params is not None else {}
            total = count_jobs(dict(params), list(config.hydra.overrides.task))
            name = config.get("experiment_name") or "sweep"
            _PROGRESS.append(Progress(total, str(name)).__enter__())
        except Exception:  # progress is never a reason for a sweep to fail
            _PROGRESS.clear()

    def on_job_end(self, config: DictConfig, job_return: Any, **kwargs: Any) -> None:
        if _PROGRESS:
            try:
                task = [o for o in config.hydra.overrides.task if "experiment=" not in o]
                _PROGRESS[0].step(" ".join(task))
            except Exception:  # progress is never a reason for a sweep to fail
                _PROGRESS.clear()

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        try:
            counts = sweep_counts(config.hydra.sweep.dir)
            if _PROGRESS:
                _PROGRESS.pop().__exit__(None, None, None)  # never raises
        finally:
            _HELD.close()
        print(
            "mcmr run: sweep finished: " + ", ".join(f"{v} {k}" for k, v in counts.items()),
            file=sys.stderr,
        )
        if counts["failed"] or counts["incomplete"]:
            raise SystemExit(1)
