"""The stress corpus (``experiment=stress``): per clip and variant, whether mcmr's method solves,
which acceptance tests it passes, and its time per frame against DB-WS's; the verdict
"mcmr keeps the motion on every variant"."""

from __future__ import annotations

import numpy as np
import pandas as pd

from mcmr.optimize.settings import SolverConfig
from mcmr.report.summary import ACCEPTANCE, Claim, _accept

METHOD, BASE = "mcmr", "db_ws"
MAX_MEDIAN_RATIO, MAX_RATIO, MAX_MS_AT_2X = 2.0, 4.0, 15.0
"""Speed targets: mcmr / DB-WS time per frame, median over the corpus and per clip; ms per frame
at 2.0x."""


def _case(row: pd.Series) -> str:
    v = row.get("override.variant")
    if isinstance(v, str) and v:
        return v
    return f"scales [{row.get('scales', '?')}]"


def _solved(row: pd.Series) -> bool:
    if row.get("status") != "ok":
        return False
    return float(row.get("bone_err_max", 1.0)) <= 1e-6 and bool(row.get("converged"))


def _exact(row: pd.Series) -> bool:
    """Solved and stationary on the exact constraint gradients too (``kkt_residual_exact``
    within the solver's default ``kkt_tol``, 1e-5; a job run with a looser ``solver.kkt_tol``
    reads as held): a solve whose held rows (``solver.hold_after``) could not be polished away
    is stationary on its held rows only."""
    v = row.get("kkt_residual_exact", row.get("kkt_residual"))
    unknown = v is None or pd.isna(v)  # a job from before the residual was recorded
    return _solved(row) and (unknown or float(v) < SolverConfig().kkt_tol)


def stress_table(df: pd.DataFrame) -> pd.DataFrame:
    """One row per (sequence, variant): mcmr solved, tests passed (and which failed), its time
    per frame, DB-WS's, and their ratio."""
    df = df.copy()
    if "sequence" not in df or df.empty:
        return pd.DataFrame()
    seq = df["sequence"].where(df["sequence"].notna(), df.get("override.sequence"))
    df["sequence"] = seq
    df["case"] = df.apply(_case, axis=1)
    method = df["method"].where(df["method"].notna(), df.get("override.method"))
    df["method"] = method
    keys = [k for k, _ in ACCEPTANCE]
    rows = []
    for (s, case), g in df.groupby(["sequence", "case"], sort=False):
        own, base = g[g["method"] == METHOD], g[g["method"] == BASE]
        if own.empty:
            continue
        r = own.iloc[0]
        row = {"sequence": s, "variant": case}
        if r.get("status") != "ok":
            err = str(r.get("error") or r.get("status"))
            row.update(solved="no", passed=f"0/{len(keys)}", failed=f"{r.get('status')}: "
                       + err[:90])  # fmt: skip
        else:
            a = _accept(r)
            row.update(
                solved=("yes" if _exact(r) else "held") if _solved(r) else "no",
                passed=f"{sum(a.values())}/{len(keys)}",
                failed=", ".join(k for k in keys if not a[k]) or "-",
            )
        t_own = float(r["t_retarget_per_frame"]) if r.get("status") == "ok" else np.nan
        ok_base = base[base["status"] == "ok"]
        t_base = float(ok_base.iloc[0]["t_retarget_per_frame"]) if len(ok_base) else np.nan
        row["mcmr ms/frame"] = round(1e3 * t_own, 2) if np.isfinite(t_own) else None
        row["DB-WS ms/frame"] = round(1e3 * t_base, 2) if np.isfinite(t_base) else None
        ratio = t_own / t_base if np.isfinite(t_own) and np.isfinite(t_base) else np.nan
        row["mcmr / DB-WS"] = round(ratio, 2) if np.isfinite(ratio) else None
        rows.append(row)
    return pd.DataFrame(rows)


def per_variant(table: pd.DataFrame) -> pd.DataFrame:
    """Solves and full passes per variant, over the clips."""
    if table.empty:
        return table
    t = table.assign(
        _solved=table["solved"] != "no",
        _passed=table["passed"].str.split("/").map(lambda p: p[0] == p[1]),
    )
    out = t.groupby("variant", sort=False).agg(
        clips=("sequence", "count"),
        solved=("_solved", "sum"),
        passed_every_test=("_passed", "sum"),
        median_ratio=("mcmr / DB-WS", "median"),
    )
    return out.reset_index()


def stress_claim(table: pd.DataFrame) -> Claim:
    """The verdict on the whole corpus."""
    claim = "mcmr keeps the motion on every variant of the stress corpus (beyond the paper)"
    rule = (
        "each clip x variant passes every acceptance test; reproduced if all do, partly if at "
        "least 90% do and 98% solve; timing: mcmr / DB-WS time per frame at most "
        f"{MAX_MEDIAN_RATIO:g} median and {MAX_RATIO:g} on every clip, at most {MAX_MS_AT_2X:g} "
        "ms/frame at 2.0x"
    )
    if table.empty:
        return Claim(claim, "-", "no stress jobs", "not measured", rule)
    n = len(table)
    solved = int((table["solved"] != "no").sum())
    held = int((table["solved"] == "held").sum())
    passed = int(table["passed"].str.split("/").map(lambda p: p[0] == p[1]).sum())
    ratio = table["mcmr / DB-WS"].astype(float)
    a2 = table[table["variant"].isin(["a2", "fps30", "fps120", "zup", "smpl2", "lab2"])]
    ms2 = a2["mcmr ms/frame"].astype(float)
    failing = table[table["passed"].str.split("/").map(lambda p: p[0] != p[1])]
    measured = (
        f"{passed}/{n} cases pass every test, {solved}/{n} solve"
        + (
            f" ({held} of them stationary on held rows only, {solved - held}/{n} on the exact ones)"
            if held
            else ""
        )
        + "; mcmr / DB-WS time per frame "
        f"median {np.nanmedian(ratio):.2f}, max {np.nanmax(ratio):.2f}; at 2.0x at most "
        f"{np.nanmax(ms2):.1f} ms/frame"
        + (
            "; failing: "
            + "; ".join(
                f"{r.sequence} {r.variant} ({r.failed})" for r in failing.itertuples()
            )  # fmt: skip
            if len(failing)
            else ""
        )
    )
    if passed == n:
        verdict = "reproduced"
    elif passed >= 0.9 * n and solved >= 0.98 * n:
        verdict = "partly reproduced"
    else:
        verdict = "not reproduced"
    return Claim(claim, "-", measured, verdict, rule)
