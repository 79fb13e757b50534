"""The paper's claims beside what a run measured, each with a verdict computed from the data.

Verdicts: ``reproduced``, ``partly reproduced``, ``not reproduced`` or ``not measured`` (the jobs
needed are absent); the rule of each is written next to it in the summary.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from mcmr.paper import TABLE1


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
    d = d[d["method"].isin(["srp_wos", "srp_ws", "db_wos", "db_ws"])]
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
