"""Hydra callbacks (registered in ``conf/config.yaml``).

:class:`SweepOutcome` counts the failed jobs of a multirun from their ``status.json`` files once
the sweep ends, so that ``mcmr run -m`` exits non-zero when any job failed, whichever launcher
ran the jobs (the joblib and submitit launchers run them in other processes).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from mcmr.pipeline import STATUS_JSON


class SweepOutcome(Callback):
    last: dict[str, int] | None = None
    """Status counts of the last multirun that ended in this process."""

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        counts = {"ok": 0, "failed": 0, "incomplete": 0}
        from mcmr.jobs import read_status

        for f in Path(config.hydra.sweep.dir).rglob(STATUS_JSON):
            status = (read_status(f.parent) or {}).get("status")
            key = status if status in ("ok", "failed") else "incomplete"
            counts[key] += 1
        SweepOutcome.last = counts
