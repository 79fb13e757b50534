"""Who made a results file: command, commit, date and machine, written into every file."""

from __future__ import annotations

import datetime as dt
import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

PACKAGES = ("mcmr", "numpy", "scipy", "hydra-core", "omegaconf", "pandas", "matplotlib", "joblib")


def _commit() -> str:
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            # results/ is what the reproduce run itself rewrites: not a change of the code
            [
                "git",
                "-C",
                str(root),
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                ".",
                ":(exclude)results",
            ],  # fmt: skip
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return head + (" (with uncommitted changes)" if dirty else "")


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _blas() -> str:
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return "unknown (threadpoolctl not installed)"
    import numpy  # noqa: F401  (loads the BLAS so that it can be inspected)

    libs = [i for i in threadpool_info() if i.get("user_api") == "blas"]
    return (
        "; ".join(
            f"{i.get('internal_api')} {i.get('version')} ({i.get('num_threads')} threads)"
            for i in libs
        )
        or "none found"
    )


def jobs_blas(threads: list, kernels: list) -> str:
    """The BLAS thread counts and kernels a set of jobs ran with (from their metrics.json)."""
    t = sorted({int(v) for v in threads if v == v and v is not None})
    k = sorted({str(v) for v in kernels if isinstance(v, str)})
    if not t:
        return "not recorded by the jobs"
    return f"{' and '.join(map(str, t))} thread{'s' if t != [1] else ''} ({'; '.join(k)})"


def provenance(command: str | None = None, job_blas: str | None = None) -> dict[str, str]:
    """Command, commit, UTC date, machine (CPU, cores, BLAS threads) and package versions.

    ``job_blas``: what the jobs behind the file ran with (:func:`jobs_blas`); the ``blas`` entry
    is the process writing the file."""
    versions = []
    for p in PACKAGES:
        try:
            versions.append(f"{p} {metadata.version(p)}")
        except metadata.PackageNotFoundError:
            versions.append(f"{p} (not installed)")
    return {
        "command": command or " ".join(["mcmr", *sys.argv[1:]]),
        "commit": _commit(),
        "date": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M:%S UTC"),
        "machine": f"{_cpu()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}",
        "blas": _blas(),
        **({"jobs_blas_threads": job_blas} if job_blas is not None else {}),
        "python": platform.python_version(),
        "packages": ", ".join(versions),
    }


def header_lines(prov: dict[str, str]) -> list[str]:
    """``key: value`` lines of the provenance, for file headers."""
    return [f"{k}: {v}" for k, v in prov.items()]
