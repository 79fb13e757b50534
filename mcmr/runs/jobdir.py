"""The job-directory format: what a finished job leaves, and the one reader of it.

A job directory holds ``run_config.yaml`` (the settings the job used), ``status.json``
(``running`` while it works, then ``ok`` or ``failed`` with the error), and, when it succeeded,
``retargeted.npz`` (positions, source, skeleton, characters, fps) and ``metrics.json``. Outputs
are written atomically and ``status.json`` last, so a directory whose status says ``ok`` is
complete.

The report, the 3D page, animations and export read jobs only through :func:`read_outputs` and
:func:`read_status`; this module imports nothing of the solver, so reading a result does not
load it.
"""

from __future__ import annotations

import json
import os
import traceback
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mcmr.core.errors import DataError
from mcmr.io.atomic import atomic_write, write_json

if TYPE_CHECKING:
    from mcmr.core.scene import Scene
    from mcmr.optimize.result import RetargetResult

OUTPUT_NPZ = "retargeted.npz"
METRICS_JSON = "metrics.json"
STATUS_JSON = "status.json"
RUN_CONFIG = "run_config.yaml"


def read_status(out_dir: Path) -> dict[str, Any] | None:
    """The job's ``status.json`` as a dict, or None if absent or unreadable."""
    try:
        return json.loads((out_dir / STATUS_JSON).read_text())
    except (OSError, ValueError):
        return None


def write_outputs(out_dir: Path, scene: Scene, result: RetargetResult, metrics: dict) -> None:
    """Write ``retargeted.npz``, then ``metrics.json``, then ``status.json`` into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)

    def w(tmp: str) -> None:
        with open(tmp, "wb") as f:
            np.savez(
                f,
                positions=result.positions,
                source=scene.positions,
                joint_names=np.asarray(scene.joint_names),
                parents=scene.parents,
                character=scene.character,
                character_names=np.asarray([c.name for c in scene.characters]),
                fps=np.float64(scene.fps),
            )

    atomic_write(out_dir / OUTPUT_NPZ, w)
    write_json(out_dir / METRICS_JSON, metrics)
    write_json(out_dir / STATUS_JSON, {"status": "ok"})


def read_outputs(run_dir: str | os.PathLike) -> dict[str, Any]:
    """A finished job's ``retargeted.npz`` arrays, and its ``metrics.json`` as ``metrics``
    ({} when absent). A missing directory, a failed job (its error quoted), one whose
    ``status.json`` is not ``ok`` (running, or killed: its files may be stale) or one without
    outputs is a DataError naming the directory."""
    d = Path(run_dir)
    if not d.is_dir():
        raise DataError(f"{d}: no such job directory")
    st = read_status(d) or {}
    if st.get("status") == "failed":
        raise DataError(
            f"{d}: the job failed ({st.get('error_type', 'error')}: {st.get('error', '?')})"
        )
    if (d / STATUS_JSON).exists() and st.get("status") != "ok":
        raise DataError(
            f"{d}: the job has not finished (status {st.get('status', 'unreadable')!r}: still "
            "running, or killed); its files may be an earlier run's, so nothing is shown"
        )
    if not (d / OUTPUT_NPZ).is_file():
        raise DataError(f"{d}: not a finished job directory ({OUTPUT_NPZ} is missing)")
    try:
        with np.load(d / OUTPUT_NPZ) as z:
            out: dict[str, Any] = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as e:  # truncated, empty, not an npz
        raise DataError(f"{d / OUTPUT_NPZ}: unreadable ({type(e).__name__}: {e})") from None
    try:
        out["metrics"] = json.loads((d / METRICS_JSON).read_text())
    except (OSError, ValueError):
        out["metrics"] = {}
    return out


def write_failure(out_dir: Path, error: BaseException, extra: dict | None = None) -> None:
    """Record a failed job: ``status.json`` with the error; no metrics or outputs."""
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in (OUTPUT_NPZ, METRICS_JSON):
        (out_dir / name).unlink(missing_ok=True)
    data = {"status": "failed", "error_type": type(error).__name__, "error": str(error)}
    data.update(extra or {})
    stats = getattr(error, "stats", None)
    if stats:
        data["stats"] = {k: v for k, v in stats.items() if not isinstance(v, list | tuple)}
    if not isinstance(error, Exception) or type(error).__module__ != "mcmr.core.errors":
        data["traceback"] = traceback.format_exception(error)
    write_json(out_dir / STATUS_JSON, data)
