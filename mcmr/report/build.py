"""``mcmr report``: from sweep directories to CSV, Markdown/HTML tables and PNG figures."""

from __future__ import annotations

import logging
from pathlib import Path

import pandas as pd

from mcmr.core.errors import McmrError
from mcmr.experiments.provenance import header_lines, jobs_blas, provenance
from mcmr.io.atomic import atomic_write_text
from mcmr.present import plots
from mcmr.report.collect import collect, long_format, status_counts
from mcmr.report.tables import quality_table, table_1a, table_1b, table_1c, to_markdown, write_table

log = logging.getLogger("mcmr")

TABLES = (
    ("table1a", "Table 1a: pre-processing time per frame and connections per joint", table_1a),
    ("table1b", "Table 1b: retargeting time per frame without and with stiffness", table_1b),
    ("table1c", "Table 1c: total time per frame of the four methods", table_1c),
    ("quality", "Quality per sequence and method (one row per job)", quality_table),
)
SCALE_METRICS = {
    "interaction_err_mean": "interaction error (m)",
    "contact_kept": "contacts kept",
    "spine_squash_c0": "spine squash (A)",
    "pose_dev_stiff_deg": "pose dev. stiff (deg)",
    "floor_penetration_max": "floor penetration (m)",
    "foot_skate": "foot skate (m/s)",
}
N_METRICS = {
    "mean_connections": "connections per joint",
    "interaction_err_mean": "interaction error (m)",
    "spine_squash_c0": "spine squash (A)",
    "t_total_per_frame": "time per frame (s)",
}


def load_jobs(sweep_dirs: list[Path]) -> pd.DataFrame:
    """Every job of every sweep directory, with a ``sweep`` column."""
    parts = []
    for d in sweep_dirs:
        df = collect(d)
        df.insert(0, "sweep", Path(d).name)
        parts.append(df)
    return pd.concat(parts, ignore_index=True)


def _contact(sequence: str) -> list[str] | None:
    try:
        from mcmr.experiments.compose import compose_run_config

        return compose_run_config(f"sequence={sequence}").sequence.contact
    except Exception:  # noqa: BLE001 - an unknown sequence just has no contact frame
        return None


def _a_at_2x(scales: str) -> bool:
    """The paper's Figure-4 case: A at 2.0x, everybody else unscaled (any number of people)."""
    v = [float(x) for x in str(scales).split(",")]
    return v[0] == 2.0 and all(x == 1.0 for x in v[1:])


def _headline(ok: pd.DataFrame) -> tuple[pd.Series, pd.Series]:
    """Masks of the ok jobs at the default N (12, or no kNN) and at each sequence's shortest
    clip: with A at 2.0x, the Figure-4 case."""
    default_n = ok["n_neighbors"].isna() | (ok["n_neighbors"] == 12)
    shortest = ok["n_frames"] == ok.groupby("sequence")["n_frames"].transform("min")
    return default_n, shortest


def _figure4_case(ok: pd.DataFrame) -> pd.DataFrame:
    default_n, shortest = _headline(ok)
    return ok[ok["scales"].map(_a_at_2x) & shortest & default_n]


def write_figures(df: pd.DataFrame, out: Path, footer: str) -> list[Path]:
    """The figures the jobs allow (a figure needs its swept variable to take several values)."""
    made: list[Path] = []
    ok = df[df["status"] == "ok"]
    if ok.empty:
        return made
    default_n, shortest = _headline(ok)
    for seq, g in _figure4_case(ok).groupby("sequence"):
        p = out / f"figure4_{seq}.png"
        if plots.figure4(g, _contact(seq), p, footer):
            made.append(p)
    scales = ok["scales"].map(plots.first_scale)
    if scales.nunique() > 2:
        sub = ok[default_n & shortest]
        p = out / "quality_vs_scale.png"
        if plots.quality_vs_scale(sub, p, footer, SCALE_METRICS):
            made.append(p)
    if ok["n_frames"].nunique() > 2:
        longest = ok.groupby("sequence")["n_frames"].transform("nunique") > 2
        p = out / "time_vs_frames.png"
        if plots.time_vs_frames(ok[longest], p, footer):
            made.append(p)
    if ok["n_neighbors"].nunique() > 2:
        p = out / "neighbors.png"
        if plots.vs_neighbors(ok[ok["scales"] == "2,1"], p, footer, N_METRICS):
            made.append(p)
    return made


def write_views(df: pd.DataFrame, out: Path, footer: str) -> list[Path]:
    """One 3D page per sequence (:func:`mcmr.present.view.write_view`): the Figure-4 case (A at
    2.0x,
    the shortest clip, N = 12), one run per method in Figure 4's order."""
    from mcmr.present.view import write_view

    made: list[Path] = []
    ok = df[df["status"] == "ok"]
    if ok.empty:
        return made
    for seq, g in _figure4_case(ok).groupby("sequence"):
        dirs = []
        for m in plots.METHOD_ORDER:
            hit = g[g["method"] == m]
            if len(hit) and (Path(hit.iloc[0]["dir"]) / "retargeted.npz").is_file():
                dirs.append(Path(hit.iloc[0]["dir"]))
        if dirs:
            try:
                made.append(write_view(dirs, out / f"view_{seq}.html", footer))
            except McmrError as e:  # one sequence's page must not stop the report
                log.warning("no 3D page for %s: %s", seq, e)
    return made


def _href(name: str) -> str:
    """A file name as a link target inside an attribute: percent-encoded, so neither a quote
    nor markup in it can leave the attribute."""
    from urllib.parse import quote

    return quote(name, safe="")


def write_index_html(out: Path, title: str, header: list[str], tables: list[tuple[str, str]],
                     figs: list[Path], views: list[Path]) -> Path:  # fmt: skip
    """``report.html``: the report's tables, figures and 3D pages, linked from one page."""
    import html as h

    rows = [f"<!-- {h.escape(x)} -->" for x in header]
    rows += [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>{h.escape(title)}</title>",
        "<style>body{font:14px system-ui,sans-serif;margin:1.5em;max-width:1100px}"
        "img{max-width:100%;border:1px solid #ddd}</style></head><body>",
        f"<h1>{h.escape(title)}</h1>",
    ]
    if views:
        rows.append("<h2>Interactive 3D (source and every method, frame by frame)</h2><ul>")
        rows += [f"<li><a href='{_href(v.name)}'>{h.escape(v.stem)}</a></li>" for v in views]
        rows.append("</ul>")
    rows.append("<h2>Tables</h2><ul>")
    rows += [f"<li><a href='{n}.html'>{h.escape(t)}</a> (<a href='{n}.csv'>CSV</a>, "
             f"<a href='{n}.md'>Markdown</a>)</li>" for n, t in tables]  # fmt: skip
    rows.append("</ul>")
    if figs:
        rows.append("<h2>Figures</h2>")
        rows += [f"<p><img src='{_href(f.name)}' alt='{h.escape(f.stem)}'></p>" for f in figs]
    rows.append("</body></html>")
    p = out / "report.html"
    atomic_write_text(p, "\n".join(rows) + "\n")
    return p


def jobs_blas_of(df: pd.DataFrame) -> str:
    """The BLAS threads and kernels the jobs of ``df`` ran with (see mcmr.core.threads)."""
    threads, kernels = (
        list(df[c]) if c in df else [] for c in ("blas_threads_actual", "blas_kernel")
    )
    return jobs_blas(threads, kernels)


def write_report(
    sweep_dirs: list[str | Path], out_dir: str | Path, command: str | None = None
) -> dict:
    """Collect the jobs of ``sweep_dirs`` and write every table and figure into ``out_dir``.

    Returns {'jobs': status counts, 'files': written paths}.
    """
    dirs = [Path(d) for d in sweep_dirs]
    df = load_jobs(dirs)  # first: a bad sweep directory fails before anything is written
    log.info("report %s: %d jobs from %s", out_dir, len(df), ", ".join(map(str, dirs)))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    prov = provenance(command, jobs_blas_of(df))
    header = header_lines(prov)
    files: list[Path] = []
    body = "".join(f"# {h}\n" for h in header)
    atomic_write_text(
        out / "jobs.csv", body + df.drop(columns=["dir"], errors="ignore").to_csv(index=False)
    )
    atomic_write_text(out / "jobs_long.csv", body + long_format(df).to_csv(index=False))
    files += [out / "jobs.csv", out / "jobs_long.csv"]
    sections = []
    for name, title, make in TABLES:
        t = make(df)
        write_table(t, out, name, title, header)
        files += [out / f"{name}.{ext}" for ext in ("csv", "md", "html")]
        sections.append(f"## {title}\n\n{to_markdown(t)}")
    if "override.variant" in df:  # a stress corpus (experiment=stress)
        from mcmr.report.stress import per_variant, stress_table

        st = stress_table(df)
        for name, title, t in (
            (
                "stress",
                "Stress corpus: mcmr per clip and variant (solved: yes; held: "
                "stationary on its held rows only, solver.hold_after; no)",
                st,
            ),
            ("stress_per_variant", "Stress corpus per variant", per_variant(st)),
        ):
            write_table(t, out, name, title, header)
            files += [out / f"{name}.{ext}" for ext in ("csv", "md", "html")]
            sections.append(f"## {title}\n\n{to_markdown(t)}")
    footer = (
        f"{prov['command']} | commit {prov['commit'][:12]} | {prov['date']} | {prov['machine']}"
        f" | BLAS {prov['jobs_blas_threads']}"
    )
    log.info("report %s: tables written; figures", out_dir)
    figs = write_figures(df, out, footer)
    files += figs
    log.info("report %s: %d figures written; 3D pages", out_dir, len(figs))
    views = write_views(df, out, footer)
    files += views
    counts = status_counts(df)
    lines = [*(f"<!-- {h} -->" for h in header), "", "# Sweep report", ""]
    lines.append("Sweeps: " + ", ".join(f"`{d}`" for d in dirs))
    lines.append("")
    lines.append("Jobs: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    lines.append("")
    bad = df[df["status"] != "ok"]
    if len(bad):
        lines += [
            "## Jobs not completed",
            "",
            to_markdown(
                bad[["sweep", "job", "status", "error", "overrides"]]
                .fillna("")
                .reset_index(drop=True)
            ),
            "",
        ]
    if views:
        lines += [
            "## Interactive 3D pages (open in a browser; they work offline)",
            "",
            *(f"- [{v.stem}]({v.name})" for v in views),
            "",
        ]
    lines += sections
    lines += [f"![{f.stem}]({f.name})\n" for f in figs]
    atomic_write_text(out / "report.md", "\n".join(lines) + "\n")
    files.append(out / "report.md")
    files.append(
        write_index_html(out, "Sweep report", header, [(n, t) for n, t, _ in TABLES], figs, views)
    )
    return {"jobs": counts, "files": files, "frame": df, "views": views}
