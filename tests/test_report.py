"""Reports from synthetic job directories with known numbers (no motion data needed)."""

import json

import numpy as np
import pandas as pd
import pytest
from helpers import mcmr
from omegaconf import OmegaConf

from mcmr.core.errors import DataError
from mcmr.report.build import write_report
from mcmr.report.collect import collect, long_format, status_counts
from mcmr.report.summary import claims
from mcmr.report.tables import quality_table, table_1a, table_1b, table_1c

METHODS = {
    "srp_wos": ("SRP-WOS", "delaunay", False),
    "srp_ws": ("SRP-WS", "delaunay", True),
    "db_wos": ("DB-WOS", "knn", False),
    "db_ws": ("DB-WS", "knn", True),
}


def _metrics(seq, method, t_pre, t_ret, conn, **q):
    label, mesh, stiff = METHODS[method]
    m = {
        "sequence": seq,
        "sequence_kind": "simple",
        "method": method,
        "method_label": label,
        "mesh": mesh,
        "stiffness": stiff,
        "n_neighbors": 12 if mesh == "knn" else None,
        "scales": "2,1",
        "n_frames": 100,
        "n_joints": 40,
        "joints_per_character": 20.0,
        "t_pre_per_frame": t_pre,
        "t_retarget_per_frame": t_ret,
        "t_total_per_frame": t_pre + t_ret,
        "iterations": 13,
        "mean_connections": conn,
        "bone_err_max": 1e-7,
        "interaction_err_mean": 0.1,
        "contact_kept": 1.0,
        "spine_squash_c0": 0.99,
        "spine_bend_deg_c0": 5.0,
        "pose_dev_stiff_deg": 3.0,
        "floor_penetration_max": 0.0,
        "penetration_max": 0.0,
    }
    m.update(q)
    m["overrides"] = [f"sequence={seq}", f"method={method}"]
    return m


def _job(root, i, status, metrics=None, overrides=None, error=None):
    d = root / str(i)
    d.mkdir(parents=True)
    st = {"status": status, "overrides": overrides or (metrics or {}).get("overrides", [])}
    if error:
        st["error"] = error
    (d / "status.json").write_text(json.dumps(st))
    if metrics is not None:
        (d / "metrics.json").write_text(json.dumps(metrics))
        (d / "retargeted.npz").write_bytes(b"")  # a job's result (tables read metrics only)


@pytest.fixture()
def sweep(tmp_path):
    root = tmp_path / "sweep"
    rows = [
        ("high_five", "srp_wos", 0.001, 0.10, 10.0, {"spine_squash_c0": 0.80}),
        ("high_five", "srp_ws", 0.003, 0.05, 11.0, {}),
        ("high_five", "db_wos", 0.002, 0.09, 12.0, {"interaction_err_mean": 0.2}),
        ("high_five", "db_ws", 0.004, 0.03, 12.0, {"interaction_err_mean": 0.05}),
    ]
    for i, (seq, m, tp, tr, c, q) in enumerate(rows):
        _job(root, i, "ok", _metrics(seq, m, tp, tr, c, **q))
    _job(root, 4, "failed", overrides=["sequence=handshake", "method=db_ws"], error="it broke")
    _job(root, 5, "running", overrides=["sequence=handshake", "method=db_wos"])
    cfg = OmegaConf.create(
        {
            "hydra": {
                "sweeper": {"params": {"sequence": "high_five,handshake"}},
                "overrides": {"task": ["method=srp_wos,srp_ws,db_wos,db_ws"]},
            }
        }
    )
    OmegaConf.save(cfg, root / "multirun.yaml")
    return root


def test_collect_counts_every_status(sweep):
    df = collect(sweep)
    assert status_counts(df) == {"ok": 4, "failed": 1, "incomplete": 1, "missing": 2}
    missing = df[df.status == "missing"]["overrides"].tolist()
    assert missing == ["sequence=handshake method=srp_wos", "sequence=handshake method=srp_ws"]
    assert df.loc[df.status == "failed", "error"].item() == "it broke"


def test_table_1a_averages_and_paper_columns(sweep):
    t = table_1a(collect(sweep)).loc[("high_five", "2,1", 100)]
    assert t["Delaunay connections"] == pytest.approx(10.5)
    assert t["Delaunay pre-processing (s/frame)"] == pytest.approx(0.002)
    assert t["distance-based pre-processing (s/frame)"] == pytest.approx(0.003)
    assert t["paper row"] == "high-five"
    assert (
        t["paper Delaunay connections"] == 12.06
        and t["paper distance-based pre-processing"] == 0.111
    )


def test_tables_1b_1c(sweep):
    df = collect(sweep)
    b = table_1b(df).loc[("high_five", "2,1", 100)]
    assert b["without stiffness (s/frame)"] == pytest.approx(0.09)
    assert b["with stiffness (s/frame)"] == pytest.approx(0.03)
    assert b["paper without stiffness"] == 7.95 and b["paper with stiffness"] == 0.30
    c = table_1c(df).loc[("high_five", "2,1", 100)]
    assert c["SRP-WOS (s/frame)"] == pytest.approx(0.101) and c["DB-WS (s/frame)"] == pytest.approx(
        0.034
    )
    assert c["paper DB-WS"] == 0.41


def test_quality_table_keeps_failed_and_missing_rows(sweep):
    q = quality_table(collect(sweep))
    assert len(q) == 8
    failed = q[q.status == "failed"]
    assert failed["sequence"].item() == "handshake" and failed["error"].item() == "it broke"
    assert q[q.status == "ok"]["interaction error, mean (m)"].notna().all()


def test_long_format_has_one_row_per_job_and_metric(sweep):
    long = long_format(collect(sweep))
    assert set(long.job) == {"0", "1", "2", "3"}
    v = long[(long.job == "3") & (long.metric == "interaction_err_mean")]["value"].item()
    assert v == pytest.approx(0.05)


def test_claims_computed_from_the_data(sweep):
    cl = {c.claim.split()[0]: c for c in claims(collect(sweep))}
    # distance-based pre-processing 0.003 vs Delaunay 0.002: slower, as the paper says
    assert cl["Pre-processing"].verdict == "reproduced" and "1.50" in cl["Pre-processing"].measured
    # DB-WOS 0.09 / DB-WS 0.03 = 3.0 >= 2
    assert cl["Stiffness"].verdict == "reproduced" and "3.00" in cl["Stiffness"].measured
    assert cl["Delaunay"].verdict == "partly reproduced"  # 10.5 vs 12: 12.5% off
    assert cl["SRP-WOS"].verdict == "reproduced"  # squash 0.80 vs 0.99
    assert cl["DB-WS"].verdict == "reproduced"
    assert cl["Retargeting"].verdict == "not measured"  # no SCMR jobs


def test_claims_not_reproduced_when_the_data_disagree(tmp_path):
    root = tmp_path / "s"
    _job(root, 0, "ok", _metrics("high_five", "db_wos", 0.001, 0.03, 12.0))
    _job(root, 1, "ok", _metrics("high_five", "db_ws", 0.001, 0.03, 12.0))
    _job(root, 2, "ok", _metrics("high_five", "srp_wos", 0.002, 0.03, 12.0))
    cl = {c.claim.split()[0]: c for c in claims(collect(root))}
    assert cl["Stiffness"].verdict == "not reproduced"
    assert cl["Pre-processing"].verdict == "not reproduced"
    assert cl["Delaunay"].verdict == "reproduced"


def test_write_report_files_and_provenance(sweep, tmp_path):
    out = tmp_path / "rep"
    res = write_report([sweep], out, "mcmr report test")
    names = {p.name for p in res["files"]}
    for t in ("table1a", "table1b", "table1c", "quality"):
        assert {f"{t}.csv", f"{t}.md", f"{t}.html"} <= names
    assert {"jobs.csv", "jobs_long.csv", "report.md"} <= names
    csv = (out / "table1c.csv").read_text()
    assert csv.startswith("# command: mcmr report test\n# commit: ")
    assert "# machine: " in csv and "# blas: " in csv and "# packages: " in csv
    t = pd.read_csv(out / "table1c.csv", comment="#")
    assert t["DB-WS (s/frame)"].iloc[0] == pytest.approx(0.034)
    md = (out / "report.md").read_text()
    assert "4 ok, 1 failed, 1 incomplete, 2 missing" in md and "it broke" in md


def test_report_command(sweep, tmp_path):
    r = mcmr("report", str(sweep), "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    assert "4 ok, 1 failed, 1 incomplete, 2 missing" in r.stdout
    assert (tmp_path / "o" / "table1a.md").is_file()


def test_report_of_a_missing_directory_fails_cleanly(tmp_path):
    r = mcmr("report", str(tmp_path / "nope"))
    assert r.returncode == 1 and "does not exist" in r.stderr and "Traceback" not in r.stderr
    with pytest.raises(DataError, match="no jobs"):
        collect(tmp_path)


def _timed(seq, method, t_ret, std, repeats=3, **kw):
    m = _metrics(seq, method, 0.002, t_ret, 12.0, **kw)
    m.update(repeats=repeats, t_retarget_std=std * m["n_frames"], t_pre_std=0.0)
    return m


@pytest.mark.parametrize(
    ("wos", "ws", "spread", "verdict"),
    [
        (0.09, 0.03, 0.001, "reproduced"),  # 3.0 +- 0.2
        (0.09, 0.03, 0.02, "not reproduced (inside the noise)"),  # 3.0 +- 4.3 contains 1
        (0.0315, 0.03, 0.003, "not reproduced (inside the noise)"),  # 1.05 +- 0.29
        (0.02, 0.03, 0.0005, "not reproduced"),  # 0.67 +- 0.03: slower, beyond the noise
        (0.045, 0.03, 0.0005, "partly reproduced"),  # 1.5 +- 0.06
    ],
)
def test_timing_verdict_says_when_the_difference_is_inside_the_noise(
    tmp_path, wos, ws, spread, verdict
):
    root = tmp_path / "s"
    _job(root, 0, "ok", _timed("high_five", "db_wos", wos, spread))
    _job(root, 1, "ok", _timed("high_five", "db_ws", ws, spread))
    c = {c.claim.split()[0]: c for c in claims(collect(root))}["Stiffness"]
    assert c.verdict == verdict
    r = wos / ws
    band = 2 * r * np.hypot(spread / wos, spread / ws)
    assert f"{r:.2f} ± {band:.2f}" in c.measured


def test_report_records_the_blas_threads_of_its_jobs(sweep, tmp_path):
    for d in ("0", "1"):
        f = sweep / d / "metrics.json"
        m = json.loads(f.read_text())
        m.update(blas_threads=1, blas_threads_actual=1, blas_kernel="openblas 0.3.31 Haswell")
        f.write_text(json.dumps(m))
    write_report([sweep], tmp_path / "rep", "mcmr report test")
    for name in ("table1a.csv", "quality.md", "jobs.csv", "report.md"):
        text = (tmp_path / "rep" / name).read_text()
        assert "jobs_blas_threads: 1 thread (openblas 0.3.31 Haswell)" in text, name


GOOD = {
    "knee_flex_change_mean_deg_c0": 2.0, "knee_flexed30_frac_c0": 0.0,
    "foot_lift_max_c0": 0.0, "foot_sink_max_c0": 0.0, "foot_lift_max_c1": 0.001,
    "foot_sink_max_c1": 0.0, "floor_penetration_max": 0.0, "lowest_joint_lift_max_c1": 0.01,
    "disp_mean_outside_c1": 0.02, "foot_slide_c0": 0.02, "foot_slide_source_c0": 0.05,
    "foot_slide_c1": 0.005, "foot_slide_source_c1": 0.05, "contact_kept": 1.0,
    "contact_gap_change": 0.01, "penetration_max": 0.0, "bone_err_max": 1e-7, "converged": True,
}  # fmt: skip


def test_motion_quality_claims_count_the_acceptance_tests(tmp_path):
    from mcmr.report.summary import acceptance_table, motion_claims

    root = tmp_path / "mq"
    bad = {**GOOD, "knee_flex_change_mean_deg_c0": 70.0, "knee_flexed30_frac_c0": 1.0,
           "lowest_joint_lift_max_c1": 0.5, "foot_sink_max_c1": 0.2}  # fmt: skip
    for i, (method, q) in enumerate((("db_ws", bad), ("mcmr", GOOD))):
        m = _metrics("high_five", "db_ws", 0.001, 0.03, 12.0, **q)
        m.update(method=method, overrides=[f"method={method}"])
        _job(root, i, "ok", m)
    df = collect(root)
    t = acceptance_table(df).set_index("method")
    assert t.loc["db_ws", "passed"] == "6/9" and t.loc["mcmr", "passed"] == "9/9"
    assert not t.loc["db_ws", "knee"] and not t.loc["db_ws", "lift"]
    folds, drags, keeps = motion_claims(df)
    assert folds.verdict == "found" and "70.0" in folds.measured
    assert drags.verdict == "found"
    assert keeps.verdict == "reproduced" and "9/9 (DB-WS 6)" in keeps.measured


def test_the_slide_test_scales_the_sources_slide_with_the_character():
    """A 4x giant whose source foot slides 5 cm in a stance may slide 20 cm (the scaled
    source's), a 0.25x character 1 cm (the floor of the test), not the unscaled 5 cm."""
    from mcmr.report.summary import _accept

    def slide_ok(scales, out):
        row = pd.Series({**GOOD, "scales": scales, "foot_slide_c0": out,
                         "foot_slide_source_c0": 0.05})  # fmt: skip
        return _accept(row)["slide"]

    assert slide_ok("4,1", 0.19) and not slide_ok("4,1", 0.21)
    assert slide_ok("1,1", 0.049) and not slide_ok("1,1", 0.051)
    assert slide_ok("0.25,1", 0.0099) and not slide_ok("0.25,1", 0.02)
