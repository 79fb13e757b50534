"""The Hydra config directory and composing a run config without a Hydra run.

Used by the command line, the in-process sweeps, the reports, tests and benchmarks alike; it
imports nothing of theirs.
"""

from __future__ import annotations

import os
from pathlib import Path

from mcmr.errors import McmrError


def conf_dir() -> Path:
    """The Hydra config directory: ``$MCMR_CONF_DIR``, else the repository's ``conf/``."""
    env = os.environ.get("MCMR_CONF_DIR")
    p = Path(env) if env else Path(__file__).resolve().parents[1] / "conf"
    if not (p / "config.yaml").is_file():
        raise McmrError(
            f"config directory {p} has no config.yaml; install mcmr from its repository "
            f"(pip install -e .) or set MCMR_CONF_DIR"
        )
    return p


def compose_run_config(*overrides: str):
    """Compose ``conf/config.yaml`` with Hydra overrides and validate it (no Hydra run needed).

    Example: ``compose_run_config("method=db_ws", "target.scales=[2.0,1.0]")``.
    """
    from hydra import compose, initialize_config_dir

    from mcmr.config import parse_run_config

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return parse_run_config(compose("config", overrides=list(overrides)))
