"""`mcmr run` through the console script, into temporary directories."""

import json

import numpy as np
import pytest
from helpers import mcmr

QUALITY = {
    "bone_err_mean",
    "interaction_err_mean",
    "interaction_err_max",
    "contact_kept",
    "pose_dev_stiff_deg",
    "pose_dev_normal_deg",
    "pose_dev_loose_deg",
    "spine_bend_deg",
    "spine_squash",
    "laplacian_energy",
    "accel_ratio",
    "jerk_ratio",
    "floor_penetration_max",
    "foot_skate",
    "penetration_max",
    "penetration_frames",
}
REQUIRED = QUALITY | {
    "n_frames",
    "n_joints",
    "mean_connections",
    "t_pre_per_frame",
    "t_retarget_per_frame",
    "t_total_per_frame",
    "iterations",
    "bone_err_max",
    "converged",
}


def test_run_writes_npz_and_metrics(data_dir, tmp_path):
    out = tmp_path / "out"
    r = mcmr(
        "run",
        "sequence=high_five",
        "method=db_ws",
        "target.scales=[2.0,1.0]",
        "sequence.stop=60",
        f"hydra.run.dir={out}",
        env={"MCMR_DATA_DIR": str(data_dir)},
    )
    assert r.returncode == 0, r.stderr
    z = np.load(out / "retargeted.npz")
    n, m = 30, 40
    assert z["positions"].shape == (n, m, 3) and z["source"].shape == (n, m, 3)
    assert z["joint_names"].shape == (m,) and z["joint_names"][0] == "Hips"
    assert list(z["character"]) == [0] * 20 + [1] * 20
    assert z["parents"][0] == -1 and z["parents"][20] == -1 and z["parents"][21] == 20
    assert float(z["fps"]) == 60.0
    metrics = json.loads((out / "metrics.json").read_text())
    assert REQUIRED <= metrics.keys()
    assert all(not isinstance(v, dict | list) for k, v in metrics.items() if k != "overrides")
    assert metrics["overrides"] == [
        "sequence=high_five",
        "method=db_ws",
        "target.scales=[2.0,1.0]",
        "sequence.stop=60",
    ]
    assert metrics["n_frames"] == n and metrics["converged"] is True
    assert metrics["bone_err_max"] <= 1e-6
    assert json.loads((out / "status.json").read_text())["status"] == "ok"


def test_relative_acceleration_override(data_dir, tmp_path):
    out = tmp_path / "rel"
    r = mcmr(
        "run",
        "method=srp_wos",
        "solver=reference",
        "solver.acceleration=relative",
        "sequence.stop=40",
        f"hydra.run.dir={out}",
        env={"MCMR_DATA_DIR": str(data_dir)},
    )
    assert r.returncode == 0, r.stderr
    z = np.load(out / "retargeted.npz")
    assert np.abs(z["positions"] - z["source"]).max() <= 1e-6
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["acceleration"] == "relative" and metrics["solver"] == "reference"


@pytest.mark.parametrize(
    "override, needle",
    [
        ("solver.morph_steps=0", "solver.morph_steps"),
        ("target.scales=[0.0,1.0]", "target.scales[0]"),
        ("mesh.n_neighbors=40", "mesh.n_neighbors"),
    ],
)
def test_bad_config_fails_cleanly(data_dir, tmp_path, override, needle):
    out = tmp_path / "bad"
    r = mcmr(
        "run",
        override,
        "sequence.stop=20",
        f"hydra.run.dir={out}",
        env={"MCMR_DATA_DIR": str(data_dir)},
    )
    assert r.returncode != 0
    assert needle in r.stderr and "Traceback" not in r.stderr
    assert not (out / "metrics.json").exists() and not (out / "retargeted.npz").exists()
    assert json.loads((out / "status.json").read_text())["status"] == "failed"


def test_missing_data_says_how_to_fetch(tmp_path):
    out = tmp_path / "nodata"
    r = mcmr("run", f"hydra.run.dir={out}", env={"MCMR_DATA_DIR": str(tmp_path / "empty")})
    assert r.returncode != 0
    assert "20_11.bvh" in r.stderr and "mcmr data fetch" in r.stderr


def test_unknown_command():
    r = mcmr("dance")
    assert r.returncode == 2 and "unknown command" in r.stderr
