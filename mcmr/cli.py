"""The ``mcmr`` command: thin wrappers that turn arguments and configs into library calls.

mcmr run [HYDRA_OVERRIDES...]     one retargeting job (or a sweep with -m), Hydra-configured
mcmr report SWEEP_DIR... [--out DIR]
                                  tables (CSV, Markdown, HTML) and figures of finished sweeps
mcmr reproduce [--out DIR] [--work DIR] [--fresh] [OVERRIDES...]
                                  run the paper's experiments, write results/paper/
mcmr export RUN_DIR [--out DIR] [--unit M] [--format bvh,csv,glb]
                                  the result as BVH (one file per character), CSV, and GLB
                                  (every character with a skinned body)
mcmr animate RUN_DIR... [--out FILE] [--step K]
                                  source and result(s) side by side: GIF (and MP4 with ffmpeg)
mcmr view RUN_DIR... [--out FILE.html]
                                  an offline 3D page: source and runs as bodies, frame slider,
                                  plots
mcmr sequence add NAME FILE... [--unit M] [--fps F] [--drop-first-frame] [--contact J1 J2]
                                  a sequence config for your own capture (user config dir)
mcmr data fetch [--from DIR] ...  fill the data directory with the motion files
mcmr data list                    show the data files and whether they are present
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from mcmr.core.errors import McmrError

log = logging.getLogger("mcmr")


def _run_hydra(args: list[str]) -> int:
    """``mcmr run``: the Hydra application :mod:`mcmr.experiments.app`, as its own program."""
    import subprocess

    return subprocess.call([sys.executable, "-m", "mcmr.experiments.app", *args])


def _data(args: list[str]) -> int:
    from mcmr.io.data import MANIFEST, fetch, resolve_data_dir

    p = argparse.ArgumentParser(prog="mcmr data", description="Manage the motion-capture files.")
    sub = p.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser(
        "fetch", help="download (or copy) every data file, checking sizes and hashes"
    )
    f.add_argument("--data-dir", help="target directory (default: $MCMR_DATA_DIR, else ./data)")
    f.add_argument("--from", dest="source", metavar="DIR", help="copy from a local folder")
    f.add_argument("--mirror", metavar="URL", help="download from URL/<path> instead of upstream")
    f.add_argument("--force", action="store_true", help="replace files already present")
    ls = sub.add_parser("list", help="list the data files and where they are")
    ls.add_argument("--data-dir")
    ns = p.parse_args(args)
    if ns.cmd == "fetch":
        fetch(ns.data_dir, ns.source, ns.mirror, ns.force)
        return 0
    root = resolve_data_dir(ns.data_dir)
    for e in MANIFEST:
        state = "present" if (root / e.path).is_file() else "missing"
        print(f"{state:8} {root / e.path}  <- {e.url}")
    return 0


def _sequence(args: list[str]) -> int:
    from mcmr.core.conventions import DEFAULT_HANDEDNESS, DEFAULT_UP_AXIS, HANDEDNESS, UP_AXES
    from mcmr.experiments.user_sequences import add_sequence

    p = argparse.ArgumentParser(prog="mcmr sequence", description="Your own sequences.")
    sub = p.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("add", help="write a sequence config for your motion files")
    a.add_argument("name")
    a.add_argument("files", nargs="+", help="one motion file per character (.bvh, .amc)")
    a.add_argument("--unit", type=float, default=1.0, help="metres per file unit (CMU: 0.056444)")
    a.add_argument("--fps", type=float, help="resample to this rate")
    a.add_argument(
        "--up-axis", choices=UP_AXES, default=DEFAULT_UP_AXIS, help="the capture's up axis"
    )
    a.add_argument("--handedness", choices=HANDEDNESS, default=DEFAULT_HANDEDNESS)
    a.add_argument("--drop-first-frame", action="store_true", help="row 0 is a T-pose")
    a.add_argument("--contact", nargs=2, metavar="JOINT", help="contact joints, one per character")
    a.add_argument("--names", nargs="+", help="character names (default A, B, ...)")
    a.add_argument("--conf-dir", help="where to write (default: $MCMR_CONF_DIR or ~/.config)")
    a.add_argument("--force", action="store_true", help="replace an existing config")
    a.add_argument("--data-dir", help="where relative files are (default: $MCMR_DATA_DIR)")
    ns = p.parse_args(args)
    path = add_sequence(
        ns.name, ns.files, ns.conf_dir, ns.unit, ns.fps, ns.drop_first_frame, ns.contact,
        ns.names, ns.force, ns.up_axis, ns.handedness,
    )  # fmt: skip
    print(path)
    from mcmr.core.errors import DataError
    from mcmr.experiments.user_sequences import write_inferred_skeleton

    try:
        skel = write_inferred_skeleton(ns.name, path, ns.data_dir, ns.force)
        print(
            f"{skel}: the skeleton inferred from the files (edit it; use with skeleton={ns.name})"
        )
    except DataError as e:  # the files are not in the data directory yet: runs infer it
        print(f"no skeleton config written ({e}); runs infer the skeleton themselves")
    if ns.conf_dir:
        print(
            f"use it with: mcmr run sequence={ns.name} 'hydra.searchpath=[file://{Path(ns.conf_dir).resolve()}]'"
        )
    else:
        print(f"use it with: mcmr run sequence={ns.name}")
    return 0


def _report(args: list[str]) -> int:
    from mcmr.experiments.progress import log_to_stderr
    from mcmr.report.build import write_report

    p = argparse.ArgumentParser(prog="mcmr report", description="Tables and figures of sweeps.")
    p.add_argument("sweep_dirs", nargs="+", type=Path, help="sweep directories (mcmr run -m)")
    p.add_argument("--out", type=Path, help="output directory (default: SWEEP_DIR/report)")
    ns = p.parse_args(args)
    out = ns.out or ns.sweep_dirs[0] / "report"
    log_to_stderr()
    res = write_report(ns.sweep_dirs, out, " ".join(["mcmr report", *args]))
    counts = ", ".join(f"{v} {k}" for k, v in res["jobs"].items())
    print(f"mcmr report: {counts}; {len(res['files'])} files in {out}")
    return 0


def _experiments(text: str) -> list[str]:
    from mcmr.reproduce import EXPERIMENTS

    names = [t for t in text.split(",") if t]
    bad = [n for n in names if n not in EXPERIMENTS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown experiment {bad}; choose from {EXPERIMENTS}")
    return names


def _reproduce(args: list[str]) -> int:
    from mcmr.experiments.progress import log_to_stderr
    from mcmr.reproduce import EXPERIMENTS, reproduce

    p = argparse.ArgumentParser(
        prog="mcmr reproduce",
        description="Run the paper's experiments and write every table and figure.",
    )
    p.add_argument("--out", type=Path, default=Path("results/paper"), help="results directory")
    p.add_argument("--work", type=Path, default=Path("outputs/reproduce"), help="job outputs")
    p.add_argument("--fresh", action="store_true", help="re-run jobs already complete")
    p.add_argument(
        "--only",
        type=_experiments,
        default=list(EXPERIMENTS),
        metavar="EXP[,EXP...]",
        help=f"comma-separated subset of {','.join(EXPERIMENTS)}",
    )
    p.add_argument("overrides", nargs="*", help="Hydra overrides appended to every experiment")
    ns = p.parse_args(args)
    log_to_stderr()  # progress lines (a bar on a terminal): mcmr.experiments.progress
    res = reproduce(
        ns.out, ns.work, ns.overrides, ns.only, ns.fresh, " ".join(["mcmr reproduce", *args])
    )
    for exp, counts in res["jobs"].items():
        print(f"{exp}: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    for c in res["claims"]:
        print(f"[{c.verdict}] {c.claim}: {c.measured}")
    print(f"mcmr reproduce: {res['elapsed']:.0f} s; summary in {ns.out / 'summary.md'}")
    return 0


def _export(args: list[str]) -> int:
    from mcmr.present.export import FORMATS, GLB_NAME, export_run

    p = argparse.ArgumentParser(prog="mcmr export", description="Export a job's result.")
    p.add_argument("run_dir", type=Path)
    p.add_argument("--out", type=Path, help="output directory (default: RUN_DIR/export)")
    p.add_argument("--unit", type=float, default=0.01, help="metres per BVH unit (0.01: cm)")
    p.add_argument("--data-dir", help="where the source files are now (default: as in the job)")
    p.add_argument(
        "--format",
        default=",".join(FORMATS),
        help=f"comma-separated, from {','.join(FORMATS)} (default: all): <character>.bvh, "
        f"positions.csv, {GLB_NAME} (skinned bodies)",
    )
    ns = p.parse_args(args)
    formats = [f.strip().lower() for f in ns.format.split(",") if f.strip()]
    for f in export_run(ns.run_dir, ns.out, ns.unit, ns.data_dir, formats):
        print(f)
    return 0


def _animate(args: list[str]) -> int:
    from mcmr.present.animate import animate

    p = argparse.ArgumentParser(prog="mcmr animate", description="Render runs as GIF/MP4.")
    p.add_argument("run_dirs", nargs="+", type=Path, help="job directories of one sequence")
    p.add_argument("--out", type=Path, help="output file stem (default: RUN_DIR/animation)")
    p.add_argument("--step", type=int, default=1, help="draw every K-th frame")
    p.add_argument("--fps", type=float, help="playback rate (default: the motion's / step)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--mp4", action="store_true", default=None, help="require MP4 as well")
    g.add_argument("--no-mp4", dest="mp4", action="store_false", help="GIF only")
    ns = p.parse_args(args)
    out = ns.out or ns.run_dirs[0] / "animation"
    for f in animate(ns.run_dirs, out, ns.step, ns.fps, ns.mp4):
        print(f)
    return 0


def _view(args: list[str]) -> int:
    from mcmr.present.view import write_view

    p = argparse.ArgumentParser(
        prog="mcmr view", description="One offline HTML page: the source and runs in 3D."
    )
    p.add_argument("run_dirs", nargs="+", type=Path, help="job directories of one sequence")
    p.add_argument("--out", type=Path, help="the page (default: RUN_DIR/view.html)")
    ns = p.parse_args(args)
    print(write_view(ns.run_dirs, ns.out or ns.run_dirs[0] / "view.html"))
    return 0


USAGE = __doc__ or ""


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(USAGE.strip())
        return 0 if argv else 2
    cmd, rest = argv[0], argv[1:]
    try:
        if cmd == "run":
            return _run_hydra(rest)
        if cmd == "data":
            return _data(rest)
        if cmd == "sequence":
            return _sequence(rest)
        if cmd == "report":
            return _report(rest)
        if cmd == "reproduce":
            return _reproduce(rest)
        if cmd == "export":
            return _export(rest)
        if cmd == "animate":
            return _animate(rest)
        if cmd == "view":
            return _view(rest)
    except McmrError as e:
        print(f"mcmr {cmd}: error: {e}", file=sys.stderr)
        return 1
    except OSError as e:  # the file system said no (a directory where a file goes, a full disk)
        where = f"{e.filename}" + (f" -> {e.filename2}" if e.filename2 else "")
        print(f"mcmr {cmd}: error: {where or 'file system'}: {e.strerror or e}", file=sys.stderr)
        return 1
    print(f"mcmr: unknown command {cmd!r}\n\n{USAGE.strip()}", file=sys.stderr)
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
