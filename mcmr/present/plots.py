"""Figures (matplotlib, PNG, Agg backend): the paper's Figure 4 grid, quality against scale,
time per frame against frames, connections and quality against N."""

from __future__ import annotations

import logging
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from mcmr.core.errors import McmrError  # noqa: E402
from mcmr.io.atomic import atomic_write  # noqa: E402
from mcmr.model.methods import METHODS, method_label  # noqa: E402
from mcmr.runs.jobdir import OUTPUT_NPZ, read_outputs  # noqa: E402

log = logging.getLogger("mcmr")

SCALED_COLOUR = "#2ca02c"  # the scaled character is green, as in the paper's Figure 4
OTHER_COLOURS = ("#1f77b4", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")


def character_colour(c: int) -> str:
    """Colour of character ``c`` in figures, pages and exported bodies (A green)."""
    return SCALED_COLOUR if c == 0 else OTHER_COLOURS[(c - 1) % len(OTHER_COLOURS)]


METHOD_ORDER = METHODS  # the paper's four, SCMR, mcmr's (mcmr.model.methods)
_LOOK = {  # colour and marker of each method in figures and pages (presentation only)
    "srp_wos": ("#d62728", "o"),
    "srp_ws": ("#ff7f0e", "s"),
    "db_wos": ("#1f77b4", "^"),
    "db_ws": ("#2ca02c", "D"),
    "scmr": ("#7f7f7f", "x"),
    "mcmr": ("#17becf", "*"),
}
METHOD_STYLE = {m: (method_label(m), *_LOOK[m]) for m in METHODS}
"""(label, colour, marker) per method; labels are the method files' own."""
FLOOR_COLOUR = "0.35"


def _order(method: str) -> int:
    """Position of a method in the figures: the paper's, SCMR, mcmr's, then the rest."""
    return METHOD_ORDER.index(method) if method in METHOD_ORDER else len(METHOD_ORDER)


def _save(fig, path: Path, footer: str) -> None:
    fig.text(0.005, 0.003, footer, fontsize=5, color="0.4", ha="left", va="bottom")

    def w(tmp: str) -> None:
        fig.savefig(tmp, dpi=110, format="png", metadata={"Description": footer})

    atomic_write(path, w)
    plt.close(fig)


def first_scale(scales: str) -> float:
    return float(str(scales).split(",")[0])


def contact_frame(source: np.ndarray, joint_names, character, contact: list[str] | None) -> int:
    """The source frame where the contact joints (one per character) are closest; without a
    contact spec, where any two characters' joints are closest."""
    if contact and len(contact) >= 2:
        idx = []
        for c, name in enumerate(contact[:2]):
            hits = np.flatnonzero((np.asarray(joint_names) == name) & (character == c))
            if len(hits) == 0:
                break
            idx.append(hits[0])
        if len(idx) == 2:
            return int(np.argmin(np.linalg.norm(source[:, idx[0]] - source[:, idx[1]], axis=1)))
    a, b = source[:, character == 0], source[:, character == 1]
    if a.shape[1] == 0 or b.shape[1] == 0:  # one character: no contact, the first frame
        return 0
    d = np.linalg.norm(a[:, :, None] - b[:, None], axis=-1).min(axis=(1, 2))
    return int(np.argmin(d))


def sample_frames(n: int, contact: int) -> list[int]:
    """Three distinct frames (fewer if the motion is shorter), the contact frame among them."""
    picks = {contact}
    for f in (contact - n // 4, contact + n // 4, contact - n // 2, contact + n // 2, 0, n - 1):
        if len(picks) == min(3, n):
            break
        if 0 <= f < n:
            picks.add(f)
    return sorted(picks)


def view_axes(source: np.ndarray, character: np.ndarray) -> np.ndarray:
    """A horizontal axis through the characters' mean positions (+Y up): the side view."""
    c0 = source[:, character == 0].mean(axis=(0, 1))
    c1 = source[:, character == 1].mean(axis=(0, 1)) if (character == 1).any() else c0 + [1, 0, 0]
    d = (c1 - c0) * np.array([1.0, 0.0, 1.0])
    n = np.linalg.norm(d)
    return d / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])


def _draw(ax, pos, parents, character, axis, lim):
    for j, p in enumerate(parents):
        if p < 0:
            continue
        col = character_colour(character[j])
        seg = pos[[p, j]]
        ax.plot(seg @ axis, seg[:, 1], color=col, lw=1.6, solid_capstyle="round")
    ax.set_xlim(*lim[0])
    ax.set_ylim(*lim[1])
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def _read_job(run_dir: Path) -> dict | None:
    """A finished job's arrays (:func:`mcmr.runs.jobdir.read_outputs`), or None (logged) where
    they cannot be read: one corrupt or unfinished job must not stop a report."""
    try:
        return read_outputs(run_dir)
    except McmrError as e:
        log.warning("%s; left out of the figure", e)
        return None


def figure4(
    jobs: pd.DataFrame,
    contact: list[str] | None,
    path: Path,
    footer: str,
    floor: float = 0.0,
) -> bool:
    """Rows: input, the four methods, SCMR, mcmr's method; columns: three frames including the
    contact frame; the floor (height ``floor``, m) as a dark line.

    ``jobs``: ok jobs of one sequence and one scale with a ``dir`` column. Returns False (no
    figure) when no job has positions.
    """
    rows = []
    for m in METHOD_ORDER:
        hit = jobs[jobs["method"] == m]
        if len(hit):
            rows.append((METHOD_STYLE[m][0], Path(hit.iloc[0]["dir"]) / OUTPUT_NPZ))
    loaded = [(label, _read_job(f.parent)) for label, f in rows if f.is_file()]
    loaded = [(label, z) for label, z in loaded if z is not None]
    if not loaded:
        return False
    first = loaded[0][1]
    src, parents, character = first["source"], first["parents"], first["character"]
    names = first["joint_names"]
    n = len(src)
    fc = contact_frame(src, names, character, contact)
    frames = sample_frames(n, fc)
    data = [("input", src)] + [(label, z["positions"]) for label, z in loaded]
    axis = view_axes(src, character)
    allpos = np.concatenate([d[1][frames] for d in data])
    h = allpos.reshape(-1, 3) @ axis
    lim = [
        (h.min() - 0.2, h.max() + 0.2),
        (min(0.0, allpos[..., 1].min()) - 0.1, allpos[..., 1].max() + 0.2),
    ]
    fig, axes = plt.subplots(len(data), len(frames), figsize=(2.6 * len(frames), 1.9 * len(data)))
    axes = np.atleast_2d(axes)
    for r, (label, pos) in enumerate(data):
        for c, f in enumerate(frames):
            ax = axes[r, c]
            _draw(ax, pos[f], parents, character, axis, lim)
            ax.axhline(floor, color=FLOOR_COLOUR, lw=0.9, zorder=0)
            if r == 0:
                ax.set_title(f"frame {f}" + (" (contact)" if f == fc else ""), fontsize=8)
            if c == 0:
                ax.set_ylabel(label, fontsize=8)
    scale = first_scale(jobs.iloc[0]["scales"])
    fig.suptitle(f"{jobs.iloc[0]['sequence']}: character A (green) at {scale}x", fontsize=9)
    fig.tight_layout(rect=(0, 0.02, 1, 0.97))
    _save(fig, path, footer)
    return True


def _lines(ax, d: pd.DataFrame, x: str, y: str, group: str = "method", styles=None):
    for key, g in d.groupby(group, sort=False):
        g = g.sort_values(x)
        label, colour, marker = (styles or METHOD_STYLE).get(key, (str(key), None, "o"))
        ax.plot(g[x], g[y], marker=marker, ms=3.5, lw=1.2, color=colour, label=label)


def _legend(ax, size: int) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=size)


def _metric_grid(ok, x: str, xlabel: str, path: Path, footer: str, metrics: dict[str, str]):
    """Rows: sequences; columns: metrics; one line per method against ``x``."""
    ok = ok.sort_values("method", key=lambda s: s.map(_order))
    seqs = list(dict.fromkeys(ok["sequence"]))
    keys = [k for k in metrics if k in ok]
    fig, axes = plt.subplots(len(seqs), len(keys), figsize=(2.9 * len(keys), 2.5 * len(seqs)))
    axes = np.atleast_2d(axes)
    for r, seq in enumerate(seqs):
        for c, k in enumerate(keys):
            ax = axes[r, c]
            _lines(ax, ok[ok["sequence"] == seq].dropna(subset=[k]), x, k)
            ax.set_title(f"{seq}: {metrics[k]}", fontsize=8)
            ax.set_xlabel(xlabel, fontsize=7)
            ax.tick_params(labelsize=7)
    _legend(axes[0, 0], 6)
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    _save(fig, path, footer)
    return True


def quality_vs_scale(df: pd.DataFrame, path: Path, footer: str, metrics: dict[str, str]) -> bool:
    ok = df[df["status"] == "ok"].copy()
    if ok.empty:
        return False
    ok["scale"] = ok["scales"].map(first_scale)
    return _metric_grid(ok, "scale", "scale of character A", path, footer, metrics)


def time_vs_frames(df: pd.DataFrame, path: Path, footer: str) -> bool:
    ok = df[df["status"] == "ok"]
    if ok.empty:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    for ax, (k, title) in zip(
        axes,
        [("t_total_per_frame", "total time per frame (s)"), ("iterations", "linearisations")],
        strict=True,
    ):
        _lines(ax, ok, "n_frames", k)
        ax.set_xticks(sorted(ok["n_frames"].unique()))
        ax.set_xlabel("frames", fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.set_ylim(bottom=0)
        ax.tick_params(labelsize=7)
    _legend(axes[0], 7)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    _save(fig, path, footer)
    return True


def vs_neighbors(df: pd.DataFrame, path: Path, footer: str, metrics: dict[str, str]) -> bool:
    ok = df[(df["status"] == "ok") & (df["mesh"] == "knn")]
    if ok.empty:
        return False
    return _metric_grid(ok, "n_neighbors", "N (neighbours per joint)", path, footer, metrics)
