"""Sweeps end to end through the console script (real data, tiny jobs): basic, joblib and
submitit-local launchers, a deliberately failing job, the report, and ``mcmr reproduce``."""

import json

import numpy as np
import pytest
from helpers import mcmr

from mcmr.report.tables import QUALITY

TINY = ["sequence=high_five", "sequence.stop=40", "solver.morph_steps=3"]
SWEEP = ["method=db_ws,scmr", "target.scales=[2.0,1.0],[-1.0,1.0]"]


def _statuses(root):
    return {
        int(d.name): json.loads((d / "status.json").read_text())
        for d in root.iterdir()
        if d.is_dir() and d.name.isdigit()
    }


def _quality(root):
    out = {}
    for d in sorted(p for p in root.iterdir() if p.is_dir() and p.name.isdigit()):
        f = d / "metrics.json"
        if f.is_file():
            m = json.loads(f.read_text())
            out[" ".join(m["overrides"])] = {k: m.get(k) for k in QUALITY}
    return out


@pytest.fixture(scope="module")
def basic_sweep(data_dir, tmp_path_factory):
    root = tmp_path_factory.mktemp("basic") / "sweep"
    r = mcmr(
        "run", "-m", *SWEEP, *TINY, f"hydra.sweep.dir={root}", env={"MCMR_DATA_DIR": str(data_dir)}
    )
    return root, r


def test_sweep_failing_job_recorded_and_others_done(basic_sweep):
    root, r = basic_sweep
    assert r.returncode == 1  # one job failed: the sweep says so...
    assert "2 ok, 2 failed" in r.stderr
    # progress in the log (stderr is no terminal here): which job, how far, elapsed, ETA
    log = r.stdout + r.stderr  # Hydra logs to stdout
    assert "sweep: 4 jobs" in log
    assert "sweep: 4/4 jobs (100%)" in log and "ETA 0 s; last: method=scmr" in log, log
    st = _statuses(root)
    assert sorted(st) == [0, 1, 2, 3]  # ...but every job ran
    assert [st[i]["status"] for i in range(4)] == ["ok", "failed", "ok", "failed"]
    assert "target.scales[0] must be a positive number" in st[1]["error"]
    assert st[1]["overrides"][:2] == ["method=db_ws", "target.scales=[-1.0,1.0]"]
    m = json.loads((root / "0" / "metrics.json").read_text())
    assert m["overrides"] == ["method=db_ws", "target.scales=[2.0,1.0]", *TINY]
    assert not (root / "1" / "metrics.json").exists()


def test_report_of_the_sweep(basic_sweep, tmp_path):
    root, _ = basic_sweep
    r = mcmr("report", str(root), "--out", str(tmp_path / "rep"))
    assert r.returncode == 0, r.stderr
    assert "2 ok, 2 failed, 0 incomplete, 0 missing" in r.stdout
    q = (tmp_path / "rep" / "quality.md").read_text()
    assert q.count("| failed |") == 2 and q.count("| ok |") == 2
    c = (tmp_path / "rep" / "table1c.md").read_text()
    assert "DB-WS (s/frame)" in c and "paper DB-WS" in c and "0.41" in c
    assert (tmp_path / "rep" / "figure4_high_five.png").stat().st_size > 10_000
    # The 3D page of the Figure-4 case, linked from report.md and report.html.
    view = tmp_path / "rep" / "view_high_five.html"
    assert view.stat().st_size > 500_000
    assert "](view_high_five.html)" in (tmp_path / "rep" / "report.md").read_text()
    index = (tmp_path / "rep" / "report.html").read_text()
    assert "href='view_high_five.html'" in index and "href='table1a.html'" in index
    from mcmr.present.view import view_data

    data = view_data([root / "0"])
    assert [p["method"] for p in data["panels"]] == ["source", "db_ws"]


def test_joblib_launcher_gives_the_same_quality(basic_sweep, data_dir, tmp_path):
    root, _ = basic_sweep
    par = tmp_path / "par"
    r = mcmr(
        "run", "-m", "hydra/launcher=parallel", *SWEEP, *TINY, f"hydra.sweep.dir={par}",
        env={"MCMR_DATA_DIR": str(data_dir)},
    )  # fmt: skip
    assert r.returncode == 1 and "2 ok, 2 failed" in r.stderr
    a, b = _quality(root), _quality(par)
    assert len(a) == 2 and a == b  # bit-identical quality numbers


def test_submitit_local_launcher(data_dir, tmp_path):
    out = tmp_path / "sub"
    r = mcmr(
        "run", "-m", "hydra/launcher=local", "method=scmr", *TINY, f"hydra.sweep.dir={out}",
        env={"MCMR_DATA_DIR": str(data_dir)},
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert _statuses(out)[0]["status"] == "ok"


def test_reproduce_tiny_end_to_end_resumes_and_is_deterministic(data_dir, tmp_path):
    args = [
        "reproduce", "--only", "paper_table1", *TINY, "solver.morph_steps=2", "timing.repeats=2",
        "method=db_ws,srp_wos,scmr",
    ]  # fmt: skip
    env = {"MCMR_DATA_DIR": str(data_dir)}
    out, work = tmp_path / "res", tmp_path / "work"
    r = mcmr(*args, "--out", str(out), "--work", str(work), env=env)
    assert r.returncode == 0, r.stderr
    # logged (no terminal): a line per experiment and per tenth of its jobs, with an ETA
    assert "mcmr reproduce: experiment 1/1 (paper_table1)" in r.stderr
    assert "paper_table1: 3 jobs" in r.stderr and "mcmr reproduce: report 1/1" in r.stderr
    for k in (1, 2, 3):
        assert f"paper_table1: {k}/3 jobs ({100 * k / 3:.0f}%" in r.stderr, r.stderr
    assert "ETA 0 s; last: " in r.stderr
    summary = (out / "summary.md").read_text()
    assert "| claim | paper | this run | verdict |" in summary
    assert summary.count("**") >= 12  # six claims, each with a bold verdict
    assert "commit: " in summary and "machine: " in summary
    assert (out / "paper_table1" / "table1a.md").is_file()
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["experiments"] == ["paper_table1"]
    assert prov["jobs_blas_threads"].startswith("1 thread (openblas ")
    assert "jobs_blas_threads: 1 thread" in (out / "paper_table1" / "table1b.csv").read_text()
    m = json.loads((work / "paper_table1" / "0" / "metrics.json").read_text())
    assert m["repeats"] == 2 and m["repeats_identical"] is True
    again = mcmr(*args, "--out", str(out), "--work", str(work), env=env)
    assert again.returncode == 0 and "ran 0, skipped 3" in (out / "summary.md").read_text()
    fresh = tmp_path / "work2"
    r2 = mcmr(*args, "--out", str(tmp_path / "res2"), "--work", str(fresh), "--fresh", env=env)
    assert r2.returncode == 0, r2.stderr
    assert _quality(work / "paper_table1") == _quality(fresh / "paper_table1")
    for i in range(3):
        a = np.load(work / "paper_table1" / str(i) / "retargeted.npz")
        b = np.load(fresh / "paper_table1" / str(i) / "retargeted.npz")
        assert np.array_equal(a["positions"], b["positions"])
