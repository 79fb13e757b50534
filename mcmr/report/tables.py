"""The paper's Table 1 (a, b, c) and a quality table from collected jobs, with the paper's own
numbers in adjacent columns; writers for CSV, Markdown and HTML with a provenance header."""

from __future__ import annotations

import html
import math
from pathlib import Path

import numpy as np
import pandas as pd

from mcmr.io.atomic import atomic_write_text
from mcmr.model.methods import MESH_METHODS, method_label
from mcmr.report.paper import paper_row

QUALITY = {
    "interaction_err_mean": "interaction error, mean (m)",
    "contact_kept": "contacts kept",
    "spine_squash_c0": "spine squash, scaled char.",
    "spine_bend_deg_c0": "spine bend, scaled char. (deg)",
    "pose_dev_stiff_deg": "pose dev., stiff (deg)",
    "pose_dev_loose_deg": "pose dev., loose (deg)",
    "penetration_max": "penetration max (m)",
    "floor_penetration_max": "floor penetration (m)",
    "foot_skate": "foot skate (m/s)",
    "jerk_ratio": "jerk ratio",
    "bone_err_max": "bone error max (rel.)",
    # Against the scaled reference (SCMR): what the metrics above miss. A, B = characters 0, 1.
    "knee_flex_change_mean_deg_c0": "knee flex change, A (deg)",
    "knee_flexed30_frac_c0": "knees flexed >30 deg more, A",
    "foot_lift_max_c0": "planted foot lift max, A (m)",
    "foot_lift_max_c1": "planted foot lift max, B (m)",
    "foot_sink_max_c1": "planted foot sink max, B (m)",
    "lowest_joint_lift_max_c1": "lowest joint lift max, B (m)",
    "root_height_ratio_c0": "root height / scaled source, A",
    "root_height_ratio_c1": "root height / scaled source, B",
    "disp_mean_outside_c1": "displacement outside interaction, B (m)",
    "foot_slide_c0": "foot slide in stance, A (m)",
    "foot_slide_c1": "foot slide in stance, B (m)",
    "laplacian_energy_scaled": "Laplacian energy, scaled targets (m^2)",
    "contact_gap_change": "hand-gap change at the contact (m)",
    "kkt_residual": "KKT residual (rel.)",
}
KEYS = ["sequence", "scales", "n_frames"]


def _ok(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["status"] == "ok"] if "status" in df else df


def _with_paper(out: pd.DataFrame, kinds: dict, columns: dict[str, str]) -> pd.DataFrame:
    """Add the paper's columns (``columns``: paper column -> our column name) per sequence."""
    for col in ["paper row", *columns.values()]:
        out[col] = None
    for idx in out.index:
        seq = idx[0] if isinstance(idx, tuple) else idx
        found = paper_row(seq, kinds.get(seq))
        if found is None:
            continue
        name, row = found
        out.at[idx, "paper row"] = name
        for p, ours in columns.items():
            out.at[idx, ours] = row[p]
    return out


def _kinds(df: pd.DataFrame) -> dict:
    if "sequence_kind" not in df:
        return {}
    return dict(zip(df["sequence"], df["sequence_kind"], strict=False))


def table_1a(df: pd.DataFrame) -> pd.DataFrame:
    """Pre-processing time per frame and connections per joint: Delaunay vs distance-based."""
    ok = _ok(df)
    ok = ok[ok["mesh"].isin(["delaunay", "knn"])]
    if ok.empty:
        return pd.DataFrame()
    g = ok.groupby(["sequence", "scales", "n_frames", "mesh"]).agg(
        joints=("joints_per_character", "first"),
        connections=("mean_connections", "mean"),
        pre=("t_pre_per_frame", "mean"),
        jobs=("t_pre_per_frame", "size"),
    )
    out = g.unstack("mesh")
    out.columns = [f"{m} {c}" for c, m in out.columns]
    keep = {"joints/char.": out.filter(like=" joints").max(axis=1)}
    res = pd.DataFrame(keep, index=out.index)
    for m, name in (("delaunay", "Delaunay"), ("knn", "distance-based")):
        if f"{m} connections" in out:
            res[f"{name} connections"] = out[f"{m} connections"]
            res[f"{name} pre-processing (s/frame)"] = out[f"{m} pre"]
    return _with_paper(
        res,
        _kinds(df),
        {
            "delaunay_connections": "paper Delaunay connections",
            "delaunay_pre": "paper Delaunay pre-processing",
            "db_connections": "paper distance-based connections",
            "db_pre": "paper distance-based pre-processing",
        },
    )


def _by_method(df: pd.DataFrame, value: str, methods: tuple[str, ...]) -> pd.DataFrame:
    ok = _ok(df)
    ok = ok[ok["method"].isin(methods)]
    if ok.empty:
        return pd.DataFrame()
    t = ok.pivot_table(index=KEYS, columns="method", values=value, aggfunc="mean")
    return t[[m for m in methods if m in t.columns]]


def table_1b(df: pd.DataFrame) -> pd.DataFrame:
    """Retargeting time per frame without and with stiffness (distance-based mesh)."""
    t = _by_method(df, "t_retarget_per_frame", ("db_wos", "db_ws"))
    if t.empty:
        return t
    t = t.rename(
        columns={"db_wos": "without stiffness (s/frame)", "db_ws": "with stiffness (s/frame)"}
    )
    it = _by_method(df, "iterations", ("db_wos", "db_ws"))
    for m, name in (("db_wos", "iterations without"), ("db_ws", "iterations with")):
        if m in it:
            t[name] = it[m]
    return _with_paper(
        t,
        _kinds(df),
        {"retarget_wos": "paper without stiffness", "retarget_ws": "paper with stiffness"},
    )


def table_1c(df: pd.DataFrame) -> pd.DataFrame:
    """Total time per frame (pre-processing + retargeting) of the four methods."""
    t = _by_method(df, "t_total_per_frame", MESH_METHODS)
    if t.empty:
        return t
    t = t.rename(columns={m: f"{method_label(m)} (s/frame)" for m in MESH_METHODS})
    return _with_paper(
        t, _kinds(df), {f"total_{m}": f"paper {method_label(m)}" for m in MESH_METHODS}
    )


def quality_table(df: pd.DataFrame) -> pd.DataFrame:
    """One row per job (sequence, scales, method, N): status and the quality metrics."""
    cols = ["sequence", "scales", "method_label", "n_neighbors", "status", "error"]
    d = df.copy()
    for c in ("sequence", "scales", "method_label"):
        if c not in d:
            d[c] = None
        src = {"sequence": "override.sequence", "method_label": "override.method"}.get(c)
        if src and src in d:
            d[c] = d[c].fillna(d[src])
    if "n_neighbors" not in d:
        d["n_neighbors"] = None
    q = [c for c in QUALITY if c in d]
    out = d[cols + q].rename(columns=QUALITY)
    out["error"] = out["error"].fillna("")
    out = out.sort_values(["sequence", "scales", "method_label"], na_position="last")
    return out.reset_index(drop=True)


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, float | np.floating):
        a = abs(float(v))
        if a == 0:
            return "0"
        if a >= 100:
            return f"{v:.1f}"
        if a >= 0.01:
            return f"{v:.3g}" if a < 1 else f"{v:.3f}".rstrip("0").rstrip(".")
        return f"{v:.2e}"
    return str(v)


def to_markdown(t: pd.DataFrame) -> str:
    """A GitHub Markdown table (index levels become the first columns)."""
    if t.empty:
        return "_no jobs for this table_\n"
    flat = t if isinstance(t.index, pd.RangeIndex) else t.reset_index()
    head = [str(c) for c in flat.columns]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, row in flat.iterrows():
        cells = [_fmt(v).replace("|", "\\|").replace("\n", " ") for v in row]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def to_html(t: pd.DataFrame, title: str) -> str:
    body = "<p>no jobs for this table</p>" if t.empty else t.to_html(na_rep="", float_format=_fmt)
    return f"<h2>{html.escape(title)}</h2>\n{body}\n"


def write_table(t: pd.DataFrame, out_dir: Path, name: str, title: str, header: list[str]) -> None:
    """``name.csv`` (with ``#`` provenance lines), ``name.md`` and ``name.html``."""
    csv = "".join(f"# {h}\n" for h in header) + t.to_csv()
    atomic_write_text(out_dir / f"{name}.csv", csv)
    prov = "\n".join(f"<!-- {h} -->" for h in header)
    atomic_write_text(out_dir / f"{name}.md", f"{prov}\n\n## {title}\n\n{to_markdown(t)}")
    page = (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"</head><body>\n{to_html(t, title)}<pre>{html.escape(chr(10).join(header))}</pre>"
        "</body></html>\n"
    )
    atomic_write_text(out_dir / f"{name}.html", page)
