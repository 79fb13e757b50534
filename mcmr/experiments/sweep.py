"""Sweeps without the Hydra launcher: the same experiment files and override grammar, expanded
by Hydra's own parser and basic sweeper, run in-process with a scene cache, resumable.

The job directories are laid out as ``mcmr run -m`` lays them out (``SWEEP_DIR/<job number>``,
``multirun.yaml`` at the top), so ``mcmr report`` reads both.
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from mcmr.core.errors import ConfigError, DataError, McmrError
from mcmr.experiments.jobs import JobOutcome, is_complete, run_job
from mcmr.experiments.progress import Progress
from mcmr.io.locks import folder_lock

MULTIRUN_YAML = "multirun.yaml"

log = logging.getLogger("mcmr")


def _expand(params: dict, task: list[str]) -> list[list[str]]:
    """Every job's overrides, as Hydra's basic sweeper orders them: one entry per key (a later
    override of a key replaces an earlier one in its place), the cartesian product of the
    sweeps, the first key varying slowest."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    conf = [f"{k}={v}" for k, v in params.items()] + list(task)
    try:
        parsed = OverridesParser.create().parse_overrides(conf)
        per_key: dict[str, list[str]] = {}
        for o in parsed:
            key = o.get_key_element()
            if not o.is_sweep_override():
                per_key[key] = [f"{key}={o.get_value_element_as_str()}"]
            elif o.is_discrete_sweep():
                per_key[key] = [f"{key}={v}" for v in o.sweep_string_iterator()]
            else:
                raise ConfigError(f"sweep overrides {conf}: {o.input_line!r} is not a list sweep")
    except HydraException as e:
        raise ConfigError(f"sweep overrides {conf}: {e}") from None
    return [list(job) for job in itertools.product(*per_key.values())]


def count_jobs(params: dict, task: list[str]) -> int:
    """How many jobs a multirun of sweeper ``params`` and command-line ``task`` runs."""
    return len(_expand(params, task))


def check_overrides(overrides: list[str]) -> None:
    """Reject, with our own error, overrides Hydra would fail on: bad syntax, an unknown config
    group option (``method=nope``, also inside sweeps), or a composition error."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    from mcmr.experiments.compose import search_dirs

    args = [a for a in overrides if not a.startswith("-")]
    try:
        parsed = OverridesParser.create().parse_overrides(args)
    except HydraException as e:
        raise ConfigError(f"bad override: {str(e).splitlines()[0]}") from None
    roots = search_dirs(args)
    for o in parsed:
        key = o.get_key_element().lstrip("+~")
        groups = [r / key for r in roots if (r / key).is_dir()]
        if not groups or o.is_delete():
            continue
        values = list(o.sweep_string_iterator()) if o.is_sweep_override() else [o.value()]
        options = sorted({p.stem for g in groups for p in g.glob("*.yaml")})
        for v in values:
            found = any((g / f"{v}.yaml").is_file() for g in groups)
            if v is not None and not found and not _plugin(o, v):
                raise ConfigError(
                    f"{o.get_key_element()}={v}: no such config; choose one of {options}"
                )
    expand_jobs(args)


def _plugin(o, value: str) -> bool:
    """Launcher configs that come with Hydra plugins (joblib, submitit_local, ...)."""
    return o.get_key_element().startswith("hydra/") and value in {
        "basic", "joblib", "submitit_local", "submitit_slurm",
    }  # fmt: skip


def expand_jobs(overrides: list[str]) -> tuple[DictConfig, list[list[str]]]:
    """The composed config (with its ``hydra`` node) and every job's overrides, in the order
    ``mcmr run -m`` would run them (the experiment's ``hydra.sweeper.params`` first)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    from mcmr.experiments.compose import conf_dir, register_schema, with_searchpath

    try:
        parsed = OverridesParser.create().parse_overrides(list(overrides))
        fixed = with_searchpath([o.input_line for o in parsed if not o.is_sweep_override()])
        register_schema()
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            cfg = compose("config", overrides=fixed, return_hydra_config=True)
    except HydraException as e:
        raise ConfigError(f"overrides {list(overrides)}: {str(e).splitlines()[0]}") from None
    return cfg, _expand(_params(cfg), overrides)


def expected_jobs(sweep_dir: Path) -> list[list[str]] | None:
    """The jobs a sweep directory should hold, from its ``multirun.yaml`` (None if absent)."""
    f = Path(sweep_dir) / MULTIRUN_YAML
    if not f.is_file():
        return None
    try:
        cfg = OmegaConf.load(f)
        params = _params(cfg)
        task = list(OmegaConf.select(cfg, "hydra.overrides.task", default=None) or [])
    except Exception as e:  # noqa: BLE001 - any unreadable file is reported as such
        raise DataError(f"{f}: not a readable Hydra multirun.yaml ({e})") from None
    return _expand(params, task)


def _compose_job(compose, overrides: list[str]) -> DictConfig:
    from hydra.errors import HydraException

    from mcmr.experiments.compose import with_searchpath

    try:
        return compose("config", overrides=with_searchpath(overrides))
    except HydraException as e:
        msg = "; ".join(str(e).splitlines()[:2])
        raise ConfigError(f"overrides {overrides}: {msg}") from None


def _params(cfg: DictConfig) -> dict:
    node = OmegaConf.select(cfg, "hydra.sweeper.params", default=None)
    return OmegaConf.to_container(node, resolve=False) if node is not None else {}


@dataclass
class SweepSummary:
    ok: int = 0
    failed: int = 0
    skipped: int = 0
    busy: int = 0

    def add(self, job: JobOutcome) -> None:
        setattr(self, job.status, getattr(self, job.status) + 1)


def run_sweep(
    overrides: list[str], sweep_dir: str | Path, resume: bool = True, label: str = "sweep"
) -> SweepSummary:
    """Run every job of the sweep ``overrides`` describe into ``sweep_dir/<n>``.

    With ``resume``, jobs already complete with the same overrides are skipped. Failing jobs are
    recorded (``status.json``) and the sweep goes on. The sweep holds ``sweep_dir``'s lock
    (:mod:`mcmr.io.locks`): a BusyError, before anything is written, if another process holds it.
    """
    cfg, jobs = expand_jobs(overrides)
    out = Path(sweep_dir)
    with folder_lock(out, f"sweep {label!r}"):
        return _run_sweep_locked(cfg, jobs, overrides, out, resume, label)


def _run_sweep_locked(
    cfg: DictConfig,
    jobs: list[list[str]],
    overrides: list[str],
    out: Path,
    resume: bool,
    label: str,
) -> SweepSummary:
    from mcmr.experiments.config import parse_run_config
    from mcmr.experiments.pipeline import load_scene

    OmegaConf.set_struct(cfg, False)
    cfg.hydra.overrides.task = list(overrides)
    OmegaConf.save(cfg, out / MULTIRUN_YAML, resolve=False)

    from hydra import compose, initialize_config_dir

    from mcmr.experiments.compose import conf_dir, register_schema

    register_schema()

    scenes: dict[str, object] = {}
    summary = SweepSummary()
    with (
        initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"),
        Progress(len(jobs), label) as bar,
    ):
        for i, job_overrides in enumerate(jobs):
            run, err, scene = None, None, None
            try:
                run = parse_run_config(_compose_job(compose, job_overrides))
                key = repr((run.sequence, run.skeleton, run.data_dir, run.limits))
                if key not in scenes and not (resume and is_complete(out / str(i), job_overrides)):
                    scenes[key] = load_scene(run.sequence, run.skeleton, run.data_dir, run.limits)
                scene = scenes.get(key)
            except McmrError as e:
                err = e
            job = run_job(run, out / str(i), job_overrides, scene, resume, err)
            summary.add(job)
            if job.status == "busy":  # only a process that ignored the sweep lock gets here
                log.warning("%s", job.error)
            bar.step(" ".join(o for o in job_overrides if "experiment=" not in o))
    return summary
