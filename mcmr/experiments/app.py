"""``mcmr run``: the Hydra application, as Hydra's own examples write one: a module-level
``@hydra.main`` task function, run as a program (``python -m mcmr.experiments.app OVERRIDES``,
which ``mcmr run OVERRIDES`` starts). One job per call of :func:`run`, through
:func:`mcmr.experiments.jobs.run_job`; ``-m`` sweeps call it once per job.

The exit status is the outcome: 1 when the job failed (single run), or when any job of a sweep
failed or did not finish (:class:`mcmr.experiments.hydra_callbacks.SweepOutcome`, whichever
launcher ran the jobs). Bad overrides, an output directory below a file and a folder another
process is writing are refused before Hydra starts (nothing written).
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from mcmr.core.errors import ConfigError, McmrError
from mcmr.core.paths import conf_dir
from mcmr.experiments.compose import register_resolvers, register_schema

log = logging.getLogger("mcmr")
register_resolvers()  # the user's config directory on the search path (conf/config.yaml)
register_schema()  # RunConfig, which conf/config.yaml extends


@hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
def run(cfg: DictConfig) -> None:
    """One job into Hydra's output directory; a failed single run exits with status 1."""
    from mcmr.experiments.config import parse_run_config
    from mcmr.experiments.jobs import run_job

    hc = HydraConfig.get()
    out = Path(hc.runtime.output_dir)
    overrides = list(hc.overrides.task)
    job_cfg, cfg_error = None, None
    try:
        job_cfg = parse_run_config(cfg)
    except McmrError as e:
        cfg_error = e
    resume = bool(job_cfg.resume) if job_cfg else False
    job = run_job(job_cfg, out, overrides, resume=resume, config_error=cfg_error)
    if job.status == "skipped":
        log.info("already complete, skipped: %s", out)
    elif job.status in ("failed", "busy"):  # busy: another process is running this very job
        if job.status == "failed":
            log.error("job failed: %s", job.error)
        print(f"mcmr run: error: {job.error}", file=sys.stderr)
        if hc.mode == RunMode.RUN:
            raise SystemExit(1)  # a sweep goes on; SweepOutcome counts it
    else:
        m = job.metrics
        log.info(
            "%s on %s: %d frames, %.4f s/frame, bone error %.2e -> %s",
            m["method"], m["sequence"], m["n_frames"], m["t_total_per_frame"],
            m["bone_err_max"], out,
        )  # fmt: skip


def check_before_start(args: list[str]) -> None:
    """What is refused before Hydra writes anything: bad overrides, an unknown config option, an
    output directory below a file, a folder another mcmr process holds."""
    from mcmr.experiments.sweep import check_overrides
    from mcmr.io.locks import BusyError, busy_message, is_locked_elsewhere

    check_overrides(args)  # our own error for an unknown method, sequence, ... (no output made)
    for a in args:
        key, sep, value = a.lstrip("+~").partition("=")
        if not sep or key not in ("hydra.run.dir", "hydra.sweep.dir") or "${" in value:
            continue
        p = Path(value)
        for q in (p, *p.parents):
            if q.exists() and not q.is_dir():
                raise ConfigError(f"{key}={value}: {q} is a file, not a directory")
        if (owner := is_locked_elsewhere(p)) is not None:
            what = "job (mcmr run)" if key == "hydra.run.dir" else "sweep (mcmr run -m)"
            raise BusyError(busy_message(p, owner, what))


def main() -> None:
    try:
        check_before_start(sys.argv[1:])
    except McmrError as e:
        print(f"mcmr run: error: {e}", file=sys.stderr)
        raise SystemExit(1) from None
    except OSError as e:
        print(f"mcmr run: error: {e.filename}: {e.strerror or e}", file=sys.stderr)
        raise SystemExit(1) from None
    run()


if __name__ == "__main__":
    main()
