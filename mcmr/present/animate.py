"""``mcmr animate RUN_DIR...``: source and results side by side as a GIF (and MP4 with ffmpeg).

One run: two panels, source | result. Several runs of one sequence: the source, then one panel
per run (labelled by method). Side view (+Y up) along the line between the characters, the
same axes in every panel, so a scaled character is visibly scaled; one colour per character.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402

from mcmr.core.errors import ConfigError, DataError  # noqa: E402
from mcmr.present.plots import OTHER_COLOURS, SCALED_COLOUR, view_axes  # noqa: E402
from mcmr.runs.jobdir import read_outputs  # noqa: E402

COLOURS = (SCALED_COLOUR, *OTHER_COLOURS)


def ffmpeg_path() -> str | None:
    """An ffmpeg binary: on PATH, else the one of the ``imageio-ffmpeg`` wheel, else None."""
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError:
        return None


def animate(
    run_dirs: list[str | Path],
    out: str | Path,
    step: int = 1,
    fps: float | None = None,
    mp4: bool | None = None,
    dpi: int = 80,
) -> list[Path]:
    """Render the runs' motion; returns the files written (GIF, and MP4 when possible).

    Args:
        step: draw every ``step``-th frame. fps: playback rate (default: the motion's / step).
        mp4: also write MP4 (None: when an ffmpeg binary is available; True: required).
    """
    if step < 1:
        raise ConfigError(f"animate: step must be >= 1, got {step}")
    runs = [read_outputs(d) for d in run_dirs]
    src = runs[0]["source"]
    for d, r in zip(run_dirs, runs, strict=True):
        if r["source"].shape != src.shape or not np.allclose(r["source"], src):
            raise DataError(f"{d}: not the same sequence as {run_dirs[0]} (sources differ)")
    parents, character = runs[0]["parents"], runs[0]["character"]
    names = [str(n) for n in runs[0]["character_names"]]
    scales = str(runs[0]["metrics"].get("scales", "")).split(",")
    panels = [("source", src)] + [
        (r["metrics"].get("method_label") or Path(d).name, r["positions"])
        for d, r in zip(run_dirs, runs, strict=True)
    ]
    axis = view_axes(src, character)
    allpos = np.concatenate([p for _, p in panels])
    h = allpos.reshape(-1, 3) @ axis
    xlim = (h.min() - 0.2, h.max() + 0.2)
    ylim = (min(0.0, allpos[..., 1].min()) - 0.05, allpos[..., 1].max() + 0.15)
    frames = np.arange(0, len(src), step)
    cols = len(panels) if len(panels) <= 4 else int(np.ceil(np.sqrt(len(panels))))
    rows = int(np.ceil(len(panels) / cols))
    w = float(np.clip(3.0 * (xlim[1] - xlim[0]) / max(ylim[1] - ylim[0], 1e-9) + 0.3, 2.0, 6.0))
    fig, axes = plt.subplots(rows, cols, figsize=(w * cols, 3.5 * rows), squeeze=False)
    lines = []
    for k, ax in enumerate(axes.ravel()):
        if k >= len(panels):
            ax.axis("off")
            continue
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.axhline(0.0, color="0.35", lw=1.0, zorder=0)  # the floor
        ax.set_title(panels[k][0], fontsize=9)
        segs = []
        for j, p in enumerate(parents):
            if p >= 0:
                (ln,) = ax.plot([], [], color=COLOURS[character[j] % len(COLOURS)], lw=2.0)
                segs.append((ln, p, j))
        lines.append(segs)
    handles = [
        plt.Line2D([], [], color=COLOURS[c % len(COLOURS)], lw=2.0,
                   label=f"{n}" + (f" ({scales[c]}x)" if c < len(scales) and scales[c] else ""))
        for c, n in enumerate(names)
    ]  # fmt: skip
    fig.legend(handles=handles, loc="lower center", ncol=len(names), fontsize=8, frameon=False)
    stamp = fig.text(0.01, 0.97, "", fontsize=8, va="top")
    fig.tight_layout(rect=(0, 0.06, 1, 0.95))

    def draw(i: int):
        f = frames[i]
        for (_, pos), segs in zip(panels, lines, strict=False):
            for ln, p, j in segs:
                seg = pos[f, [p, j]]
                ln.set_data(seg @ axis, seg[:, 1])
        stamp.set_text(f"frame {f}")
        return [ln for segs in lines for ln, _, _ in segs] + [stamp]

    src_fps = float(runs[0]["fps"])
    rate = fps or src_fps / step
    anim = animation.FuncAnimation(fig, draw, frames=len(frames), blit=False)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    written = []
    gif = out.with_suffix(".gif")
    tmp = gif.with_name(f".{gif.stem}.part.gif")
    anim.save(tmp, writer=animation.PillowWriter(fps=rate), dpi=dpi)
    tmp.replace(gif)
    written.append(gif)
    exe = ffmpeg_path() if mp4 is not False else None
    if mp4 and exe is None:
        raise DataError("animate: MP4 asked for but no ffmpeg found (pip install imageio-ffmpeg)")
    if exe is not None:
        plt.rcParams["animation.ffmpeg_path"] = exe
        mp = out.with_suffix(".mp4")
        tmp = mp.with_name(f".{mp.stem}.part.mp4")
        anim.save(tmp, writer=animation.FFMpegWriter(fps=rate, codec="libx264"), dpi=dpi)
        tmp.replace(mp)
        written.append(mp)
    plt.close(fig)
    return written
