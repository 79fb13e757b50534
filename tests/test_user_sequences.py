"""A user's own capture, a config file away: ``mcmr sequence add`` writes a sequence config
outside the repository, found through ``MCMR_CONF_DIR`` or Hydra's ``hydra.searchpath``."""

import json

from helpers import mcmr

FILES = ["cmu_cgspeed_mb2010/20_11.bvh", "cmu_cgspeed_mb2010/21_11.bvh"]
OPTS = ["--unit", "0.056444", "--fps", "60", "--drop-first-frame", "--contact", "RightHand",
        "RightHand"]  # fmt: skip
RUN = ["method=db_ws", "sequence.stop=30", "solver.morph_steps=2"]


def _env(data_dir, **kw):
    return {"MCMR_DATA_DIR": str(data_dir), **kw}


def test_sequence_add_and_run_through_hydra_searchpath(data_dir, tmp_path):
    user = tmp_path / "myconf"
    env = _env(data_dir, XDG_CONFIG_HOME=str(tmp_path / "xdg"))
    r = mcmr("sequence", "add", "mine", *FILES, *OPTS, "--conf-dir", str(user), env=env)
    assert r.returncode == 0, r.stderr
    assert (user / "sequence" / "mine.yaml").is_file()
    out = tmp_path / "run"
    search = f"hydra.searchpath=[file://{user}]"
    r = mcmr("run", "sequence=mine", search, *RUN, f"hydra.run.dir={out}", env=env)
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["sequence"] == "mine" and m["n_frames"] == 15 and m["converged"]
    # without the search path the sequence is unknown, and the error lists what there is
    r = mcmr("run", "sequence=mine", *RUN, f"hydra.run.dir={tmp_path / 'no'}", env=env)
    assert r.returncode == 1 and "sequence=mine: no such config" in r.stderr
    assert "Traceback" not in r.stderr


def test_sequence_add_to_mcmr_conf_dir_is_found_without_options(data_dir, tmp_path):
    user = tmp_path / "conf_env"
    env = _env(data_dir, MCMR_CONF_DIR=str(user))
    r = mcmr("sequence", "add", "pair", *FILES, *OPTS, env=env)
    assert r.returncode == 0, r.stderr
    assert str(user / "sequence" / "pair.yaml") in r.stdout
    out = tmp_path / "run"
    r = mcmr("run", "sequence=pair", *RUN, f"hydra.run.dir={out}", env=env)
    assert r.returncode == 0, r.stderr
    # the same motion as the shipped high_five config
    ref = tmp_path / "ref"
    r2 = mcmr("run", "sequence=high_five", *RUN, f"hydra.run.dir={ref}", env=env)
    assert r2.returncode == 0, r2.stderr
    a = json.loads((out / "metrics.json").read_text())
    b = json.loads((ref / "metrics.json").read_text())
    assert a["interaction_err_mean"] == b["interaction_err_mean"]
    assert a["contact_gap_source"] == b["contact_gap_source"]


def test_sequence_add_refuses_bad_names_and_overwrites(data_dir, tmp_path):
    env = _env(data_dir, MCMR_CONF_DIR=str(tmp_path / "c"))
    for bad, needle in (
        ("../evil", "use letters, digits"),
        ("high_five", "one of mcmr's own"),
    ):
        r = mcmr("sequence", "add", bad, *FILES, env=env)
        assert r.returncode == 1 and needle in r.stderr, r.stderr
    r = mcmr("sequence", "add", "x", "a.txt", env=env)
    assert r.returncode == 1 and "not a motion file" in r.stderr
    assert mcmr("sequence", "add", "twice", *FILES, env=env).returncode == 0
    r = mcmr("sequence", "add", "twice", *FILES, env=env)
    assert r.returncode == 1 and "use --force" in r.stderr


def test_three_people_from_files_run_and_report(data_dir, tmp_path):
    """sequence=trio: the high-five pair and a third person (18_01, cut to the same frames,
    3 m to the side), through ``mcmr run -m`` and ``mcmr report``."""
    sweep = tmp_path / "sweep"
    r = mcmr("run", "-m", "sequence=trio", "method=db_ws,mcmr", "target.scales=[2.0,1.0,1.0]",
             "solver.morph_steps=3", f"hydra.sweep.dir={sweep}", env=_env(data_dir))  # fmt: skip
    assert r.returncode == 0, r.stderr
    for job in ("0", "1"):
        m = json.loads((sweep / job / "metrics.json").read_text())
        assert m["n_characters"] == 3 and m["n_joints"] == 60 and m["converged"]
        assert m["bone_err_max"] < 1e-6 and "lowest_joint_lift_max_c2" in m
    mc = json.loads((sweep / "1" / "metrics.json").read_text())
    # the third person, alone and unscaled, stays on its source motion under mcmr's method
    assert mc["disp_mean_c2"] < 0.02 and mc["foot_lift_max_c2"] < 0.02
    rep = mcmr("report", str(sweep), "--out", str(tmp_path / "rep"))
    assert rep.returncode == 0, rep.stderr
    assert "2 ok" in rep.stdout and (tmp_path / "rep" / "figure4_trio.png").is_file()
