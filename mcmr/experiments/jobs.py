"""One job of a sweep, run so that a sweep loses nothing.

A job directory holds ``status.json`` (``running`` while it works, then ``ok`` or ``failed``),
and, when it succeeded, ``metrics.json`` and ``retargeted.npz``. Both the Hydra entry point
(``mcmr run``) and ``mcmr reproduce`` run jobs through :func:`run_job`, which holds the
directory's lock (:mod:`mcmr.io.locks`) from the resume check to the last file written.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcmr.core.errors import McmrError
from mcmr.core.scene import Scene
from mcmr.experiments.config import RunConfig
from mcmr.experiments.pipeline import run_to_dir
from mcmr.io.atomic import remove_stale_parts, write_json
from mcmr.io.locks import BusyError, folder_lock
from mcmr.runs.jobdir import METRICS_JSON, OUTPUT_NPZ, STATUS_JSON, read_status, write_failure

log = logging.getLogger("mcmr")

STALE_OUTPUTS = (METRICS_JSON, OUTPUT_NPZ)
"""An earlier run's results, removed when a job starts in the same directory."""


@dataclass
class JobOutcome:
    """What happened to one job: status 'ok', 'failed', 'skipped' (already complete) or 'busy'
    (another process is running it; nothing was done)."""

    status: str
    out_dir: Path
    metrics: dict[str, Any] = field(default_factory=dict)
    error: str | None = None


def is_complete(out_dir: Path, overrides: list[str]) -> bool:
    """True if ``out_dir`` holds a successful job with exactly these overrides, its metrics
    and its positions (``retargeted.npz``)."""
    st = read_status(out_dir)
    if not st or st.get("status") != "ok" or not (out_dir / METRICS_JSON).is_file():
        return False
    if not (out_dir / OUTPUT_NPZ).is_file():  # the positions are the job's result
        return False
    try:
        recorded = json.loads((out_dir / METRICS_JSON).read_text()).get("overrides")
    except (OSError, ValueError):
        return False
    return recorded == list(overrides)


def run_job(
    run: RunConfig | None,
    out_dir: str | Path,
    overrides: list[str],
    scene: Scene | None = None,
    resume: bool = False,
    config_error: McmrError | None = None,
) -> JobOutcome:
    """Run one job into ``out_dir``; never raises for a failing job (except on interrupt).

    ``config_error``: the job's config did not validate; it is recorded as a failed job.
    """
    out = Path(out_dir)
    overrides = list(overrides)
    if resume and is_complete(out, overrides):  # read-only: also in a folder one cannot write
        return JobOutcome("skipped", out)
    try:
        with folder_lock(out, "job"):
            return _run_locked(run, out, overrides, scene, resume, config_error)
    except BusyError as e:
        return JobOutcome("busy", out, error=str(e))
    except OSError as e:  # the folder cannot be written: nothing can be recorded in it
        error = f"{e.filename or out}: {e.strerror or e}"
        log.error("job %s cannot run: %s", out, error)
        return JobOutcome("failed", out, error=f"{type(e).__name__}: {error}")


def _run_locked(
    run: RunConfig | None,
    out: Path,
    overrides: list[str],
    scene: Scene | None,
    resume: bool,
    config_error: McmrError | None,
) -> JobOutcome:
    if resume and is_complete(out, overrides):
        return JobOutcome("skipped", out)
    remove_stale_parts(out)  # an interrupted earlier attempt's temporary files
    write_json(out / STATUS_JSON, {"status": "running", "overrides": overrides})
    # then an earlier run's outputs go: a job killed from here on leaves no result that could
    # pass for its own (and readers refuse a directory whose status is not ok)
    for name in STALE_OUTPUTS:
        (out / name).unlink(missing_ok=True)
    try:
        if config_error is not None:
            raise config_error
        assert run is not None
        metrics = run_to_dir(run, out, scene, {"overrides": overrides})
    except Exception as e:  # a failing job must not stop the sweep; recorded with its type
        write_failure(out, e, {"overrides": overrides})
        if not isinstance(e, McmrError):
            log.exception("job %s failed with an unexpected error", out)
        return JobOutcome("failed", out, error=f"{type(e).__name__}: {e}")
    return JobOutcome("ok", out, metrics)
