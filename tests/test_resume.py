"""Sweeps lose nothing: a sweep killed midway and started again completes with every job once;
the same config run twice gives identical arrays."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
from helpers import mcmr

from mcmr.report.collect import collect, status_counts

SWEEP = [
    "method=srp_wos,srp_ws,db_wos,db_ws,scmr", "sequence.stop=40", "solver.morph_steps=3",
    "resume=true",
]  # fmt: skip


def _status(d):
    try:
        return json.loads((d / "status.json").read_text())["status"]
    except (OSError, ValueError, KeyError):
        return None


def test_killed_sweep_resumes_with_every_job_once(data_dir, tmp_path):
    root = tmp_path / "sweep"
    args = [sys.executable, "-m", "mcmr.cli", "run", "-m", *SWEEP, f"hydra.sweep.dir={root}"]
    env = {**os.environ, "MCMR_DATA_DIR": str(data_dir)}
    p = subprocess.Popen(
        args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    t0 = time.time()
    while _status(root / "1") != "ok" and p.poll() is None and time.time() - t0 < 300:
        time.sleep(0.02)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    before = status_counts(collect(root))
    assert before["ok"] >= 2 and before["ok"] < 5, before  # killed midway
    assert before["incomplete"] + before["missing"] == 5 - before["ok"]
    first = (root / "0" / "metrics.json").stat().st_mtime_ns
    r = subprocess.run(args, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "5 ok, 0 failed, 0 incomplete" in r.stderr
    df = collect(root)
    assert status_counts(df) == {"ok": 5, "failed": 0, "incomplete": 0, "missing": 0}
    assert sorted(df["method"]) == ["db_wos", "db_ws", "scmr", "srp_wos", "srp_ws"]
    assert (root / "0" / "metrics.json").stat().st_mtime_ns == first  # skipped, not redone


def test_same_config_twice_gives_identical_arrays(data_dir, tmp_path):
    outs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        r = mcmr(
            "run", "method=db_ws", "target.scales=[2.0,1.0]", "sequence.stop=60",
            f"hydra.run.dir={out}", env={"MCMR_DATA_DIR": str(data_dir)},
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
        outs.append(np.load(out / "retargeted.npz"))
    for key in ("positions", "source", "parents", "character"):
        assert np.array_equal(outs[0][key], outs[1][key]), key
