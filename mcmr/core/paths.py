"""Where mcmr finds its configs: the repository's ``conf/`` (or ``$MCMR_CONF_DIR``) and the
user's own config directory. Read by the experiment layer's Hydra composition and by the model
layer's method table (:mod:`mcmr.model.methods`) alike."""

from __future__ import annotations

import os
from pathlib import Path

from mcmr.core.errors import McmrError

CONF_ENV = "MCMR_CONF_DIR"


def conf_dir() -> Path:
    """The primary Hydra config directory: the repository's ``conf/``, or ``$MCMR_CONF_DIR`` when
    that holds a ``config.yaml`` of its own (a full replacement)."""
    env = os.environ.get(CONF_ENV)
    full = env and (Path(env) / "config.yaml").is_file()
    p = Path(env) if full else Path(__file__).resolve().parents[2] / "conf"
    if not (p / "config.yaml").is_file():
        raise McmrError(
            f"config directory {p} has no config.yaml; install mcmr from its repository "
            f"(pip install -e .) or set MCMR_CONF_DIR"
        )
    return p


def user_conf_dir() -> Path:
    """Where a user's own configs live (``mcmr sequence add`` writes there): ``$MCMR_CONF_DIR``
    (without a config.yaml: configs added to the repository's), else
    ``$XDG_CONFIG_HOME/mcmr/conf`` (default ``~/.config/mcmr/conf``)."""
    env = os.environ.get(CONF_ENV)
    if env and not (Path(env) / "config.yaml").is_file():
        return Path(env).expanduser()
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "mcmr" / "conf"
