"""Collect a sweep's job directories from disk into one pandas DataFrame (one row per job).

Every expected job appears: ``ok`` (metrics present), ``failed`` (status.json with the error),
``incomplete`` (started, not finished: interrupted) or ``missing`` (in the sweep's
``multirun.yaml`` but never started).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from mcmr.core.errors import DataError
from mcmr.experiments.config import is_safe_name
from mcmr.experiments.sweep import expected_jobs
from mcmr.runs.jobdir import METRICS_JSON, OUTPUT_NPZ, STATUS_JSON

STATUSES = ("ok", "failed", "incomplete", "missing")
ID_COLUMNS = ("job", "status", "error", "overrides")
NAMES = ("sequence", "method")
"""Metrics that become file names and links in the report: safe names only."""
NUMBERS = (
    "n_frames", "n_joints", "scale_max", "t_pre", "t_retarget", "t_pre_per_frame",
    "t_retarget_per_frame", "t_total_per_frame", "iterations", "mean_connections",
)  # fmt: skip
"""Metrics the tables compute with: numbers (or null) only."""
COLUMNS = (
    "experiment", "sequence", "sequence_kind", "method", "method_label", "mesh", "stiffness",
    "n_neighbors", "scales", *NUMBERS,
)  # fmt: skip
"""Columns every collected frame has (NaN where no job measured them: a sweep where nothing
finished still gives its tables, empty)."""


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _job_dirs(sweep_dir: Path) -> list[Path]:
    """Directories of jobs: any directory below ``sweep_dir`` holding a status.json."""
    return sorted(
        (p.parent for p in sweep_dir.rglob(STATUS_JSON)), key=lambda p: _sort_key(sweep_dir, p)
    )


def _sort_key(root: Path, p: Path) -> tuple:
    rel = p.relative_to(root).parts
    return tuple((0, int(x), "") if x.isdigit() else (1, 0, x) for x in rel)


def metrics_problem(metrics: object) -> str | None:
    """Why a job's ``metrics.json`` cannot be trusted (None if it can): not an object, a name
    that is not a safe file name (a path, markup), or a non-numeric count or time."""
    if not isinstance(metrics, dict):
        return "metrics.json is not an object"
    for key in NAMES:
        if not is_safe_name(metrics.get(key)):
            return f"metrics.json: {key} {str(metrics.get(key))[:40]!r} is not a safe name"
    for key in NUMBERS:
        v = metrics.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
            return f"metrics.json: {key} {str(v)[:40]!r} is not a number"
    return None


def _parse_overrides(overrides: list[str]) -> dict[str, str]:
    out = {}
    for o in overrides or []:
        k, _, v = o.partition("=")
        out[f"override.{k.lstrip('+~')}"] = v
    return out


def collect(sweep_dir: str | Path) -> pd.DataFrame:
    """One row per job of ``sweep_dir`` with its status, error, overrides and metrics."""
    root = Path(sweep_dir)
    if root.exists() and not root.is_dir():
        raise DataError(f"sweep directory {root} is a file, not a directory")
    if not root.is_dir():
        raise DataError(f"sweep directory {root} does not exist")
    rows = []
    seen: list[list[str]] = []
    for d in _job_dirs(root):
        st = _read_json(d / STATUS_JSON) or {"status": "incomplete", "error": "unreadable status"}
        status = st.get("status")
        row: dict = {"job": str(d.relative_to(root)), "dir": str(d), "error": st.get("error")}
        if status == "ok":
            metrics = _read_json(d / METRICS_JSON)
            problem = None if metrics is None else metrics_problem(metrics)
            if metrics is None:
                status, row["error"] = "incomplete", "status ok but metrics.json unreadable"
            elif not (d / OUTPUT_NPZ).is_file():
                status, row["error"] = "incomplete", f"status ok but {OUTPUT_NPZ} is missing"
            elif problem:
                status, row["error"] = "incomplete", problem
            else:
                row.update(metrics)
        elif status != "failed":
            status = "incomplete"
        row["status"] = status
        ov = row.get("overrides") or st.get("overrides") or []
        row["overrides"] = " ".join(ov)
        row.update(_parse_overrides(ov))
        seen.append(list(ov))
        rows.append(row)
    for ov in expected_jobs(root) or []:
        if ov not in seen:
            rows.append({"job": None, "status": "missing", "overrides": " ".join(ov)})
            rows[-1].update(_parse_overrides(ov))
    if not rows:
        raise DataError(f"{root} holds no jobs (no status.json below it, no multirun.yaml)")
    df = pd.DataFrame(rows)
    for c in COLUMNS:
        if c not in df.columns:
            df[c] = np.nan
    front = [c for c in ID_COLUMNS if c in df.columns]
    return df[front + [c for c in df.columns if c not in front]]


def status_counts(df: pd.DataFrame) -> dict[str, int]:
    """Jobs per status (every status listed, zeros included)."""
    counts = df["status"].value_counts()
    return {s: int(counts.get(s, 0)) for s in STATUSES}


def long_format(df: pd.DataFrame) -> pd.DataFrame:
    """Tidy form: one row per (job, metric) with the job's settings as id columns."""
    ids = [
        c
        for c in (
            "job", "status", "experiment", "sequence", "sequence_kind", "method", "method_label",
            "mesh", "stiffness", "n_neighbors", "scales", "n_frames", "n_joints", "solver",
            "overrides",
        )
        if c in df.columns
    ]  # fmt: skip
    values = [
        c
        for c in df.columns
        if c not in ids and not c.startswith("override.") and pd.api.types.is_numeric_dtype(df[c])
    ]
    return df[df["status"] == "ok"].melt(id_vars=ids, value_vars=values, var_name="metric")
