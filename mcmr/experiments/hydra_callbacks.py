"""Hydra callbacks (registered in ``conf/config.yaml``).

:class:`SweepOutcome` holds the sweep folder's lock (:mod:`mcmr.io.locks`) from the start of a
multirun to its end, so that a second ``mcmr run -m`` on the same folder is refused before it
runs anything; and it counts the failed jobs from their ``status.json`` files once the sweep
ends, so that ``mcmr run -m`` exits non-zero when any job failed, whichever launcher ran the jobs
(the joblib and submitit launchers run them in other processes).
"""

from __future__ import annotations

from contextlib import ExitStack
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from mcmr.core.errors import McmrError
from mcmr.runs.jobdir import STATUS_JSON, read_status


class SweepRefused(BaseException):
    """Raised through Hydra when the sweep folder is locked; ``mcmr run`` turns ``error`` into
    its one-line message and a non-zero exit (Hydra prints a traceback for an Exception)."""

    def __init__(self, error: McmrError) -> None:
        super().__init__(str(error))
        self.error = error


_HELD = ExitStack()
"""The sweep lock of this process's multirun; module state, not the callback's, since launchers
pickle the callback to send it to their workers (a lock cannot be pickled)."""


class SweepOutcome(Callback):
    last: dict[str, int] | None = None
    """Status counts of the last multirun that ended in this process."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        from mcmr.io.locks import BusyError, folder_lock

        try:
            _HELD.enter_context(folder_lock(config.hydra.sweep.dir, "sweep (mcmr run -m)"))
        except BusyError as e:
            raise SweepRefused(e) from None

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        counts = {"ok": 0, "failed": 0, "incomplete": 0}

        try:
            for f in Path(config.hydra.sweep.dir).rglob(STATUS_JSON):
                status = (read_status(f.parent) or {}).get("status")
                key = status if status in ("ok", "failed") else "incomplete"
                counts[key] += 1
            SweepOutcome.last = counts
        finally:
            _HELD.close()
