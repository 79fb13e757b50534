"""The Hydra config directory and composing a run config without a Hydra run.

Used by the command line, the in-process sweeps, the reports, tests and benchmarks alike; it
imports nothing of theirs.
"""

from __future__ import annotations

from pathlib import Path

from mcmr.core.paths import CONF_ENV, conf_dir, user_conf_dir

__all__ = [
    "CONF_ENV",
    "compose_run_config",
    "conf_dir",
    "search_dirs",
    "user_conf_dir",
    "with_searchpath",
]


USER_CONF_RESOLVER = "mcmr_user_conf"


def register_resolvers() -> None:
    """``${mcmr_user_conf:}``: the user's config directory where it exists, else the primary
    one (``conf/config.yaml`` puts it on Hydra's search path, so ``mcmr run`` finds the user's
    own configs without an added override)."""
    from omegaconf import OmegaConf

    def user_conf() -> str:
        user = user_conf_dir()
        return str((user if user.is_dir() else conf_dir()).resolve())

    OmegaConf.register_new_resolver(USER_CONF_RESOLVER, user_conf, replace=True)


SCHEMA = "mcmr_schema"


def register_schema() -> None:
    """:class:`mcmr.experiments.config.RunConfig` as the schema ``conf/config.yaml`` extends
    (Hydra's structured-config schema): every default is the dataclasses' own, the yaml files
    state only choices and what differs, and every key can still be overridden."""
    from hydra.core.config_store import ConfigStore

    from mcmr.experiments.config import RunConfig

    global _SCHEMA_STORED
    if not _SCHEMA_STORED:  # once per process (imports the config schema: called on use)
        ConfigStore.instance().store(name=SCHEMA, node=RunConfig)
        _SCHEMA_STORED = True


_SCHEMA_STORED = False


register_resolvers()


def _searchpath_override(overrides: list[str]) -> str | None:
    return next((o for o in overrides if o.lstrip("+").startswith("hydra.searchpath=")), None)


def with_searchpath(overrides: list[str] | tuple[str, ...]) -> list[str]:
    """``overrides`` with the user config directory on Hydra's search path (when it exists and
    the overrides do not set ``hydra.searchpath`` themselves)."""
    out = list(overrides)
    user = user_conf_dir()
    if user.is_dir() and _searchpath_override(out) is None:
        out.append(f"hydra.searchpath=[file://{user.resolve()}]")
    return out


def search_dirs(overrides: list[str] | tuple[str, ...]) -> list[Path]:
    """Every config directory a composition with ``overrides`` searches: the primary one, then
    the ``file://`` entries of a ``hydra.searchpath`` override (or the user config directory)."""
    dirs = [conf_dir()]
    o = _searchpath_override(with_searchpath(overrides))
    if o is not None:
        value = o.split("=", 1)[1].strip().strip("[]")
        for entry in (e.strip().strip("'\"") for e in value.split(",")):
            if entry.startswith("file://"):
                dirs.append(Path(entry[len("file://") :]))
    return dirs


def compose_run_config(*overrides: str):
    """Compose ``conf/config.yaml`` with Hydra overrides and validate it (no Hydra run needed).

    Example: ``compose_run_config("method=db_ws", "target.scales=[2.0,1.0]")``.
    """
    from hydra import compose, initialize_config_dir

    from mcmr.experiments.config import parse_run_config

    register_schema()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return parse_run_config(compose("config", overrides=with_searchpath(overrides)))
