"""``mcmr reproduce``: run the paper's experiments and write every table, figure and the claims
summary into one results directory (default ``results/paper``).

Each experiment (``conf/experiment/<name>.yaml``) runs as a resumable in-process sweep into
``WORK_DIR/<name>`` (job outputs, not committed); its report goes to ``OUT_DIR/<name>/``; the
claims summary to ``OUT_DIR/summary.md``.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import pandas as pd

from mcmr.experiments.provenance import header_lines, provenance
from mcmr.experiments.sweep import run_sweep
from mcmr.io.atomic import atomic_write_text, write_json
from mcmr.io.locks import folder_lock
from mcmr.report.build import jobs_blas_of, write_report
from mcmr.report.stress import per_variant, stress_claim, stress_table
from mcmr.report.summary import acceptance_table, claims, motion_claims, summary_markdown
from mcmr.report.tables import table_1a, table_1b, table_1c, to_markdown

log = logging.getLogger("mcmr")

EXPERIMENTS = (
    "paper_table1", "scale_sweep", "neighbor_sweep", "frames_sweep", "motion_quality", "stress",
)  # fmt: skip
COMPANIONS = {"stress": ("stress_trio",)}
"""Sweeps run with an experiment and reported with it (the trio has three characters, so it
cannot be crossed with the two-person variants)."""


def reproduce(
    out_dir: str | Path = "results/paper",
    work_dir: str | Path = "outputs/reproduce",
    extra_overrides: list[str] | tuple[str, ...] = (),
    experiments: list[str] | tuple[str, ...] = EXPERIMENTS,
    fresh: bool = False,
    command: str | None = None,
) -> dict:
    """Run ``experiments`` (with ``extra_overrides`` appended to each) and write the results.

    With ``fresh=False`` jobs already complete in ``work_dir`` are not run again.
    Returns per-experiment job counts and the claims. ``work_dir`` and ``out_dir`` are locked for
    the whole run (:mod:`mcmr.io.locks`): a second ``mcmr reproduce`` on either is refused.
    """
    out, work = Path(out_dir), Path(work_dir)
    with folder_lock(work, "mcmr reproduce"), folder_lock(out, "mcmr reproduce"):
        return _reproduce(out, work, extra_overrides, experiments, fresh, command)


def _reproduce(
    out: Path,
    work: Path,
    extra_overrides: list[str] | tuple[str, ...],
    experiments: list[str] | tuple[str, ...],
    fresh: bool,
    command: str | None,
) -> dict:
    t0 = time.perf_counter()
    done = {}
    for k, exp in enumerate(experiments, 1):
        log.info("mcmr reproduce: experiment %d/%d (%s), %.0f s", k, len(experiments), exp,
                 time.perf_counter() - t0)  # fmt: skip
        s = run_sweep([f"experiment={exp}", *extra_overrides], work / exp, not fresh, exp)
        for extra in COMPANIONS.get(exp, ()):
            t = run_sweep([f"experiment={extra}", *extra_overrides], work / extra, not fresh, extra)
            s.ok, s.failed, s.skipped = s.ok + t.ok, s.failed + t.failed, s.skipped + t.skipped
            s.busy += t.busy
        done[exp] = s
    elapsed_runs = time.perf_counter() - t0
    reports = {}
    for k, exp in enumerate(experiments, 1):
        dirs = [work / exp, *(work / e for e in COMPANIONS.get(exp, ()))]
        log.info("mcmr reproduce: report %d/%d (%s), %.0f s", k, len(experiments), exp,
                 time.perf_counter() - t0)  # fmt: skip
        reports[exp] = write_report(dirs, out / exp, command)
    frames = pd.concat([reports[e]["frame"] for e in experiments], ignore_index=True)
    prov = provenance(command, jobs_blas_of(frames))
    header = header_lines(prov)
    sections = []
    cl = []
    if "paper_table1" in experiments:
        t1 = reports["paper_table1"]["frame"]  # the jobs its report collected
        cl = claims(t1)
        for title, make in (
            ("Table 1a: pre-processing", table_1a),
            ("Table 1b: retargeting time", table_1b),
            ("Table 1c: total time", table_1c),
        ):
            sections.append(f"## {title}\n\n{to_markdown(make(t1))}")
    if "motion_quality" in experiments:
        mq = reports["motion_quality"]["frame"]
        cl = cl + motion_claims(mq)
        acc = acceptance_table(mq)
        if not acc.empty:
            atomic_write_text(
                out / "motion_quality" / "acceptance.md",
                "".join(f"<!-- {h} -->\n" for h in header)
                + "\n# Acceptance tests of the motion-quality issue, per job\n\n"
                + to_markdown(acc)
                + "\n",
            )
            sections.append(
                "## Motion quality: acceptance tests per job "
                "([motion_quality/acceptance.md](motion_quality/acceptance.md))\n\n"
                + to_markdown(acc)
            )
    if "stress" in experiments:
        st = stress_table(reports["stress"]["frame"])
        cl = cl + [stress_claim(st)]
        if not st.empty:
            sections.append(
                "## Stress corpus: mcmr on captures it was not built on "
                "([stress/stress.md](stress/stress.md))\n\n" + to_markdown(per_variant(st))
            )
    elapsed = time.perf_counter() - t0
    jobs = "\n".join(
        f"- [{e}]({e}/report.md): "
        + ", ".join(f"{v} {k}" for k, v in reports[e]["jobs"].items())
        + f"; this invocation ran {done[e].ok + done[e].failed}, skipped {done[e].skipped}"
        + (
            "; 3D: " + ", ".join(f"[{v.stem[5:]}]({e}/{v.name})" for v in reports[e]["views"])
            if reports[e]["views"]
            else ""
        )
        for e in experiments
    )
    extra = (
        "## Experiments\n\n"
        + jobs
        + f"\n\nWall time of this invocation: {elapsed_runs:.0f} s running jobs, {elapsed:.0f} s "
        "in all (jobs already complete are skipped; `--fresh` re-runs everything).\n\n"
        + "\n".join(sections)
    )
    atomic_write_text(out / "summary.md", summary_markdown(cl, header, extra))
    write_json(
        out / "provenance.json",
        {**prov, "elapsed_s": round(elapsed, 1), "experiments": list(experiments)},
    )
    return {"jobs": {e: reports[e]["jobs"] for e in experiments}, "claims": cl, "elapsed": elapsed}
