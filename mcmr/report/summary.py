"""The paper's claims beside what a run measured, each with a verdict computed from the data.

Verdicts: ``reproduced``, ``partly reproduced``, ``not reproduced`` or ``not measured`` (the jobs
needed are absent); the rule of each is written next to it in the summary.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from mcmr.model.methods import MESH_METHODS
from mcmr.report.paper import TABLE1


@dataclass
class Claim:
    claim: str
    paper: str
    measured: str
    verdict: str
    rule: str


def _ok(df: pd.DataFrame, **eq) -> pd.DataFrame:
    d = df[df["status"] == "ok"]
    for k, v in eq.items():
        if k not in d:
            return d.iloc[0:0]
        d = d[d[k] == v]
    return d


def _per_seq(d: pd.DataFrame, col: str) -> dict[str, float]:
    return {s: float(g[col].mean()) for s, g in d.groupby("sequence")}


def _fmt_seq(values: dict[str, float], fmt: str) -> str:
    return ", ".join(f"{s} {format(v, fmt)}" for s, v in values.items())


def _paper_ratio(num: str, den: str) -> str:
    r = TABLE1[num] / TABLE1[den]
    return ", ".join(f"{r[k]:.2f} ({k})" for k in ("high-five", "handshake"))


def _none(claim: str, paper: str, rule: str) -> Claim:
    return Claim(claim, paper, "no jobs for this claim", "not measured", rule)


NOISE_SIGMAS = 2.0


@dataclass
class TimingRatio:
    """``num / den`` of mean per-frame times, with the spread over the jobs' repeats.

    ``rel_spread``: relative standard deviation of the ratio, from each side's per-repeat
    standard deviation (``<t>_std``); 0 when a job ran once (spread not measured).
    """

    ratio: float
    rel_spread: float
    repeats: int

    @property
    def low(self) -> float:
        return self.ratio * (1 - NOISE_SIGMAS * self.rel_spread)

    @property
    def high(self) -> float:
        return self.ratio * (1 + NOISE_SIGMAS * self.rel_spread)

    def inside_noise(self, value: float = 1.0) -> bool:
        """True if ``value`` is within the ratio's noise band (never with one repeat)."""
        return self.repeats > 1 and self.low <= value <= self.high

    def __str__(self) -> str:
        if self.repeats < 2:
            return f"{self.ratio:.2f} (1 repeat: spread not measured)"
        return f"{self.ratio:.2f} ± {NOISE_SIGMAS * self.rel_spread * self.ratio:.2f}"


def _mean_sd(g: pd.DataFrame, col: str) -> tuple[float, float, int]:
    """Mean per-frame time of jobs ``g``, the RMS of their per-repeat standard deviations
    (0 where a job ran once) and the fewest repeats of any of them."""
    base = col.removesuffix("_per_frame")
    std_col = f"{base}_std"
    reps = int(g["repeats"].min()) if "repeats" in g and g["repeats"].notna().all() else 1
    sd = 0.0
    if reps > 1 and std_col in g:
        sd = float(np.sqrt(np.mean((g[std_col].astype(float) / g["n_frames"]) ** 2)))
    return float(g[col].astype(float).mean()), sd, reps


def timing_ratios(num: pd.DataFrame, den: pd.DataFrame, col: str) -> dict[str, TimingRatio]:
    """Per sequence, the ratio of ``col`` (a ``*_per_frame`` time) between two sets of jobs."""
    out = {}
    for s, a in num.groupby("sequence"):
        b = den[den["sequence"] == s]
        if b.empty:
            continue
        (ma, sa, ra), (mb, sb, rb) = _mean_sd(a, col), _mean_sd(b, col)
        rel = float(np.hypot(sa / ma, sb / mb)) if ma > 0 and mb > 0 else float("inf")
        out[s] = TimingRatio(ma / mb, rel, min(ra, rb))
    return out


def _timing_verdict(r: dict[str, TimingRatio], full: float, partly: float | None) -> str:
    """``reproduced`` if every ratio's noise band lies above ``full``, ``partly`` above
    ``partly``; ``inside the noise`` if any band contains 1; else ``not reproduced``."""
    if any(v.inside_noise(1.0) for v in r.values()):
        return "not reproduced (inside the noise)"
    if all(v.low >= full for v in r.values()):
        return "reproduced"
    if partly is not None and all(v.low > partly for v in r.values()):
        return "partly reproduced"
    return "not reproduced"


NOISE_RULE = (
    f"ratio ± {NOISE_SIGMAS:g} standard deviations over the timing repeats of each job; where "
    "that band contains 1 the difference is inside the noise"
)


def preprocessing(t1: pd.DataFrame) -> Claim:
    claim = "Pre-processing is a little slower with the distance-based mesh than with Delaunay"
    paper = "DB / Delaunay pre-processing time: " + _paper_ratio("db_pre", "delaunay_pre")
    rule = f"reproduced if DB / Delaunay > 1 on every sequence beyond the noise; {NOISE_RULE}"
    d = _ok(t1, scales="2,1")
    if d.empty or not {"delaunay", "knn"} <= set(d["mesh"]):
        return _none(claim, paper, rule)
    r = timing_ratios(_ok(d, mesh="knn"), _ok(d, mesh="delaunay"), "t_pre_per_frame")
    verdict = _timing_verdict(r, 1.0, None)
    return Claim(claim, paper, "DB / Delaunay: " + _fmt_seq(r, ""), verdict, rule)


def stiffness_speed(t1: pd.DataFrame) -> Claim:
    claim = "Stiffness cuts the retargeting time"
    paper = "DB-WOS / DB-WS retargeting time: " + _paper_ratio("retarget_wos", "retarget_ws")
    rule = (
        "reproduced if DB-WOS / DB-WS >= 2 on every sequence beyond the noise, partly if > 1.1; "
        f"{NOISE_RULE}. The repeats run back to back inside a job, so a change of machine load "
        "between jobs is not in the band: the linearisation counts, which do not depend on the "
        "machine, are given beside"
    )
    d = _ok(t1, scales="2,1")
    wos, ws = _ok(d, method="db_wos"), _ok(d, method="db_ws")
    if wos.empty or ws.empty:
        return _none(claim, paper, rule)
    r = timing_ratios(wos, ws, "t_retarget_per_frame")
    ia, ib = _per_seq(wos, "iterations"), _per_seq(ws, "iterations")
    verdict = _timing_verdict(r, 2.0, 1.1)
    its = ", ".join(f"{s} {ia[s]:.0f} vs {ib[s]:.0f}" for s in r)
    measured = f"DB-WOS / DB-WS: {_fmt_seq(r, '')} (linearisations {its})"
    return Claim(claim, paper, measured, verdict, rule)


def delaunay_connections(t1: pd.DataFrame) -> Claim:
    claim = "Delaunay tetrahedralisation gives about 12 connections per joint"
    c = TABLE1["delaunay_connections"]
    paper = (
        f"{c['high-five']:.2f} (high-five), {c['handshake']:.2f} (handshake), "
        f"{c.min():.2f}-{c.max():.2f} over all five; "
        f"{TABLE1['joints'].min()}-{TABLE1['joints'].max()} joints/subject"
    )
    rule = "reproduced if within 10% of 12, partly if within 25%"
    d = _ok(t1, mesh="delaunay")
    if d.empty:
        return _none(claim, paper, rule)
    c = _per_seq(d, "mean_connections")
    dev = max(abs(v / 12.0 - 1) for v in c.values())
    verdict = (
        "reproduced" if dev <= 0.1 else "partly reproduced" if dev <= 0.25 else "not reproduced"
    )
    joints = int(d["joints_per_character"].iloc[0])
    return Claim(claim, paper, f"{_fmt_seq(c, '.2f')} ({joints} joints/subject)", verdict, rule)


QUALITY_RANK = {
    # metric: +1 higher is better, -1 lower is better, 0: closer to 1 is better
    "contact_kept": 1,
    "interaction_err_mean": -1,
    "spine_squash_c0": 0,
    "spine_bend_deg_c0": -1,
    "pose_dev_stiff_deg": -1,
    "floor_penetration_max": -1,
    "penetration_max": -1,
}


def best_quality(t1: pd.DataFrame) -> Claim:
    claim = "DB-WS gives the best retargeting quality of the four methods"
    paper = (
        "Figure 4 (qualitative): DB-WS keeps the interaction and the spine; others squash or bend"
    )
    rule = (
        "per sequence, the method best on each of "
        + ", ".join(QUALITY_RANK)
        + " (ties within 1% shared); reproduced if DB-WS is best on most metrics on every "
        "sequence, partly if DB-WS has the most wins overall"
    )
    d = _ok(t1, scales="2,1")
    d = d[d["method"].isin(MESH_METHODS)]
    if d["method"].nunique() < 4:
        return _none(claim, paper, rule)
    wins: dict[str, int] = {}
    per_seq = []
    for s, g in d.groupby("sequence"):
        m = g.groupby("method")[list(QUALITY_RANK)].mean()
        seq_wins = {k: 0 for k in m.index}
        n_metrics = 0
        for k, sign in QUALITY_RANK.items():
            col = m[k].dropna()
            if col.empty:
                continue
            n_metrics += 1
            score = -np.abs(col - 1) if sign == 0 else sign * col
            best = score.max()
            for meth in score.index[score >= best - 0.01 * max(abs(best), 1e-12)]:
                seq_wins[meth] += 1
        for k, v in seq_wins.items():
            wins[k] = wins.get(k, 0) + v
        per_seq.append((s, seq_wins, n_metrics))
    text = "; ".join(
        f"{s}: " + ", ".join(f"{k} {v}/{n}" for k, v in sorted(w.items(), key=lambda x: -x[1]))
        for s, w, n in per_seq
    )
    most = all(w["db_ws"] > n / 2 for _, w, n in per_seq)
    top = wins["db_ws"] >= max(wins.values())
    verdict = "reproduced" if most else "partly reproduced" if top else "not reproduced"
    return Claim(claim, paper, "metrics won: " + text, verdict, rule)


def srp_squash(t1: pd.DataFrame) -> Claim:
    claim = "SRP-WOS squashes the scaled character along the spine; stiffness prevents it"
    paper = "Figure 4: SRP-WOS squashes the green character's spine, SRP-WS and DB-WS keep it"
    rule = "reproduced if spine squash of SRP-WOS < 0.95 and of SRP-WS and DB-WS > 0.95"
    d = _ok(t1, scales="2,1")
    parts = {
        m: _per_seq(_ok(d, method=m), "spine_squash_c0") for m in ("srp_wos", "srp_ws", "db_ws")
    }
    if not all(parts.values()):
        return _none(claim, paper, rule)
    ok = all(v < 0.95 for v in parts["srp_wos"].values()) and all(
        v > 0.95 for m in ("srp_ws", "db_ws") for v in parts[m].values()
    )
    measured = "; ".join(f"{m}: {_fmt_seq(v, '.3f')}" for m, v in parts.items())
    return Claim(claim, paper, measured, "reproduced" if ok else "not reproduced", rule)


def scmr_contact(t1: pd.DataFrame) -> Claim:
    claim = "Retargeting each character alone (SCMR) loses the interaction"
    paper = "Introduction: single-character retargeting breaks contacts at large scale changes"
    rule = "reproduced if SCMR's interaction error is at least 3x DB-WS's on every sequence"
    d = _ok(t1, scales="2,1")
    a = _per_seq(_ok(d, method="scmr"), "interaction_err_mean")
    b = _per_seq(_ok(d, method="db_ws"), "interaction_err_mean")
    r = {s: a[s] / b[s] for s in a if s in b and np.isfinite(a[s]) and np.isfinite(b[s])}
    if not r:
        return _none(claim, paper, rule)
    verdict = "reproduced" if all(v >= 3 for v in r.values()) else "not reproduced"
    measured = "SCMR / DB-WS interaction error: " + _fmt_seq(r, ".1f")
    return Claim(claim, paper, measured, verdict, rule)


PAPER_METHODS = MESH_METHODS


def _fmt_cases(values: dict, fmt: str) -> str:
    return ", ".join(f"{s} {sc}x {format(v, fmt)}" for (s, sc), v in values.items())


def _per_case(d: pd.DataFrame, col: str) -> dict:
    """Mean of ``col`` per (sequence, scale of A), NaN-free."""
    out = {}
    for (seq, scales), g in d.groupby(["sequence", "scales"]):
        v = pd.to_numeric(g[col], errors="coerce").dropna() if col in g else pd.Series([])
        if len(v):
            out[(seq, scales.split(",")[0])] = float(v.mean())
    return out


def paper_folds_knees(mq: pd.DataFrame) -> Claim:
    claim = "The paper's energy folds the scaled character's knees (a squatting giant)"
    paper = "not discussed; Figure 4 shows the green character only at three frames"
    rule = (
        "found if DB-WS flexes A's knees more than the source by > 10 deg on average "
        "(knee_flex_change_mean_deg_c0) on every sequence at 2.0x"
    )
    d = _ok(mq, method="db_ws", scales="2,1")
    ch = _per_case(d, "knee_flex_change_mean_deg_c0")
    if not ch:
        return _none(claim, paper, rule)
    frac = _per_case(d, "knee_flexed30_frac_c0")
    verdict = "found" if all(v > 10 for v in ch.values()) else "not found"
    measured = (
        f"DB-WS knee flexion change of A (deg): {_fmt_cases(ch, '.1f')}; share of samples "
        f"> 30 deg more than the source: {_fmt_cases(frac, '.2f')}"
    )
    others = {m: _per_case(_ok(mq, method=m, scales="2,1"), "knee_flex_change_mean_deg_c0")
              for m in PAPER_METHODS if m != "db_ws"}  # fmt: skip
    measured += "; " + "; ".join(f"{m}: {_fmt_cases(v, '.1f')}" for m, v in others.items() if v)
    return Claim(claim, paper, measured, verdict, rule)


def paper_moves_partner(mq: pd.DataFrame) -> Claim:
    claim = "The paper's methods drag the unscaled partner off the floor (or into it)"
    paper = "not discussed"
    rule = (
        "found if, at 2.0x, the partner's lowest joint rises more than 3 cm above its source's "
        "(lowest_joint_lift_max_c1) or its planted feet sink more than 1 cm "
        "(foot_sink_max_c1) with DB-WS on every sequence"
    )
    d = _ok(mq, method="db_ws", scales="2,1")
    lift, sink = _per_case(d, "lowest_joint_lift_max_c1"), _per_case(d, "foot_sink_max_c1")
    if not lift:
        return _none(claim, paper, rule)
    found = all(lift[k] > 0.03 or sink.get(k, 0) > 0.01 for k in lift)
    measured = (
        f"DB-WS partner lowest-joint lift max (m): {_fmt_cases(lift, '.2f')}; planted-foot "
        f"sink max (m): {_fmt_cases(sink, '.2f')}"
    )
    return Claim(claim, paper, measured, "found" if found else "not found", rule)


ACCEPTANCE = (
    # key, test, description
    ("knee", "every scaled character's knee change within 10 deg and <= 5% of samples flexed "
             "30 deg more (A's when nothing is scaled)"),
    ("feet", "planted feet within 2 cm of the floor target"),
    ("floor", "no joint more than 1 cm below the floor"),
    ("lift", "no character's lowest joint ever more than 3 cm above its scaled source's"),
    ("partner", "every unscaled character's mean displacement outside the interaction <= 5 cm"),
    ("slide", "foot slide in a stance <= 1 cm or no more than the source's scaled with the "
              "character (a character twice the size slides twice as far)"),
    ("contact", "end effectors within 0.25 m in the source: distance at the closest approach "
                "within 5 cm of the source's; the declared contact pair's gap too"),
    ("capsules", "capsule penetration (scaled capsules, beyond the source's own closeness) "
                 "<= 1 cm"),
    ("bones", "bones within 1e-6 and converged (stationarity test)"),
)  # fmt: skip


def _accept(row: pd.Series) -> dict[str, bool]:
    g = row.get

    def num(k, default=0.0):
        v = g(k)
        return default if v is None or (isinstance(v, float) and np.isnan(v)) else float(v)

    scales = [float(v) for v in str(row["scales"]).split(",")]
    chars = range(len(scales))
    scaled = [c for c in chars if scales[c] != 1.0] or [0]
    unscaled = [c for c in chars if scales[c] == 1.0]
    slide = all(
        num(f"foot_slide_c{c}") <= max(0.01, scales[c] * num(f"foot_slide_source_c{c}"))
        for c in chars
    )
    # a missing value fails where the job should have measured it (a declared contact, the
    # knees of a scaled character, capsules); none where nothing exists to measure
    declared = g("contact_frame") is not None and not pd.isna(g("contact_frame"))
    gap = num("contact_gap_change", 1.0) if declared else 0.0
    contact = num("approach_change_max") <= 0.05 and gap <= 0.05
    return {
        "knee": all(
            abs(num(f"knee_flex_change_mean_deg_c{c}", 90.0)) <= 10
            and num(f"knee_flexed30_frac_c{c}", 1.0) <= 0.05
            for c in scaled
        ),
        "feet": all(
            max(num(f"foot_lift_max_c{c}"), num(f"foot_sink_max_c{c}")) <= 0.02 for c in chars
        ),
        "floor": num("floor_penetration_max") <= 0.01,
        "lift": all(num(f"lowest_joint_lift_max_c{c}") <= 0.03 for c in chars),
        "partner": all(num(f"disp_mean_outside_c{c}") <= 0.05 for c in unscaled),
        "slide": slide,
        "contact": contact,
        "capsules": num("penetration_max", 1.0) <= 0.01,
        "bones": num("bone_err_max", 1.0) <= 1e-6 and bool(g("converged")),
    }


def acceptance_table(mq: pd.DataFrame, methods=("db_ws", "mcmr")) -> pd.DataFrame:
    """Per method, sequence and scale of A: which acceptance test of the motion-quality issue
    its job passes (True/False), and how many."""
    rows = []
    for m in methods:
        for _, row in _ok(mq, method=m).iterrows():
            a = _accept(row)
            rows.append(
                {
                    "method": m,
                    "sequence": row["sequence"],
                    "scale of A": row["scales"].split(",")[0],
                    **a,
                    "passed": f"{sum(a.values())}/{len(a)}",
                }  # fmt: skip
            )
    return pd.DataFrame(rows)


def mcmr_keeps_motion(mq: pd.DataFrame) -> Claim:
    claim = "mcmr's method keeps the motion an animator would keep (beyond the paper)"
    paper = "-"
    rule = (
        "each case (sequence x scale of A) passes the tests "
        + "; ".join(f"{k}: {t}" for k, t in ACCEPTANCE)
        + ". reproduced if every case passes every test, partly if mcmr passes more tests than "
        "DB-WS in every case"
    )
    t = acceptance_table(mq)
    if t.empty or "mcmr" not in set(t["method"]):
        return _none(claim, paper, rule)
    keys = [k for k, _ in ACCEPTANCE]
    parts, all_ok, better = [], True, True
    for (seq, sc), g in t.groupby(["sequence", "scale of A"]):
        own = g[g.method == "mcmr"]
        base = g[g.method == "db_ws"]
        if own.empty:
            continue
        r = own.iloc[0]
        failed = [k for k in keys if not r[k]]
        n_own = len(keys) - len(failed)
        n_base = sum(bool(base.iloc[0][k]) for k in keys) if len(base) else 0
        all_ok &= not failed
        better &= n_own > n_base
        parts.append(
            f"{seq} {sc}x: {n_own}/{len(keys)} (DB-WS {n_base})"
            + (f", fails {', '.join(failed)}" if failed else "")
        )
    verdict = "reproduced" if all_ok else "partly reproduced" if better else "not reproduced"
    return Claim(claim, paper, "; ".join(parts), verdict, rule)


def motion_claims(mq: pd.DataFrame) -> list[Claim]:
    """The claims of the motion_quality experiment."""
    return [paper_folds_knees(mq), paper_moves_partner(mq), mcmr_keeps_motion(mq)]


def claims(table1_jobs: pd.DataFrame) -> list[Claim]:
    """Every claim, evaluated on the jobs of the ``paper_table1`` experiment."""
    return [
        f(table1_jobs)
        for f in (
            preprocessing,
            stiffness_speed,
            best_quality,
            delaunay_connections,
            srp_squash,
            scmr_contact,
        )
    ]


def summary_markdown(cl: list[Claim], header: list[str], extra: str = "") -> str:
    lines = [*(f"<!-- {h} -->" for h in header), "", "# Reproducing Naghizadeh & Cosker (2019)", ""]
    lines += ["| claim | paper | this run | verdict |", "|---|---|---|---|"]
    for c in cl:
        lines.append(f"| {c.claim} | {c.paper} | {c.measured} | **{c.verdict}** |")
    lines += ["", "Verdict rules:", ""]
    lines += [f"- {c.claim}: {c.rule}." for c in cl]
    lines += ["", extra, "", "Made by:", ""] + [f"- {h}" for h in header]
    return "\n".join(lines) + "\n"
