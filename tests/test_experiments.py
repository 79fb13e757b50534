"""Every config composes (Compose API) and validates; experiment sweeps expand as intended."""

import json
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from mcmr.core.errors import ConfigError
from mcmr.experiments.compose import register_schema
from mcmr.experiments.config import parse_run_config
from mcmr.experiments.sweep import expand_jobs

register_schema()  # RunConfig, which conf/config.yaml extends (mcmr's own compositions do this)

CONF = Path(__file__).resolve().parents[1] / "conf"
GROUPS = ("sequence", "skeleton", "mesh", "stiffness", "solver", "method", "metrics", "experiment")


def _options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


@pytest.mark.parametrize(
    "group, option", [(g, o) for g in GROUPS for o in _options(g)], ids=lambda v: str(v)
)
def test_every_config_composes_and_validates(group, option):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=[f"{group}={option}"])
    run = parse_run_config(cfg)
    if group == "method":
        assert run.method.name == option
    if group == "sequence":
        assert run.sequence.name == option and len(run.sequence.characters) >= 2
    if group == "experiment":
        assert run.experiment_name == option


@pytest.mark.parametrize("launcher", _options("hydra/launcher"))
def test_launcher_configs_compose(launcher):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=[f"hydra/launcher={launcher}"], return_hydra_config=True)
    target = cfg.hydra.launcher._target_
    assert target.startswith("hydra_plugins.")
    want = {"parallel": "joblib", "local": "submitit", "slurm": "submitit"}[launcher]
    assert want in target
    if launcher == "slurm":
        assert "Slurm" in target and cfg.hydra.launcher.timeout_min == 60


def test_every_group_has_options():
    for group in GROUPS:
        assert _options(group), group


@pytest.mark.parametrize(
    "experiment, n_jobs",
    [("paper_table1", 3 * 5), ("scale_sweep", 3 * 5 * 7), ("neighbor_sweep", 3 * 2 * 17),
     ("frames_sweep", 2 * 2 * 4), ("motion_quality", 3 * 2 * 13)],
)  # fmt: skip
def test_experiment_sweeps_expand(experiment, n_jobs):
    cfg, jobs = expand_jobs([f"experiment={experiment}"])
    assert len(jobs) == n_jobs
    assert len({tuple(j) for j in jobs}) == n_jobs  # no job twice
    assert all(f"experiment={experiment}" in j for j in jobs)


@pytest.mark.parametrize("experiment", _options("experiment"))
def test_jobs_of_every_experiment_compose_and_validate(experiment):
    """Every value of every swept key composes (each value once; Hydra's compose is slow)."""
    _, jobs = expand_jobs([f"experiment={experiment}"])
    picked, seen = [], set()
    for j in jobs:
        if not set(j) <= seen:
            picked.append(j)
            seen |= set(j)
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        runs = [parse_run_config(compose("config", overrides=j)) for j in picked]
    assert all(r.experiment_name == experiment for r in runs)
    if experiment == "frames_sweep":
        assert sorted({r.sequence.loop_to for r in runs}) == [250, 500, 1000, 2000]


def test_scale_sweep_covers_the_issue_scales_and_scmr():
    _, jobs = expand_jobs(["experiment=scale_sweep"])
    scales = {o.split("=", 1)[1] for j in jobs for o in j if o.startswith("target.scales=")}
    firsts = sorted(float(s.strip("[]").split(",")[0]) for s in scales)
    assert firsts == [0.5, 0.75, 1.25, 1.5, 2.0, 2.5, 3.0]
    assert any("method=scmr" in j for j in jobs)


def test_neighbor_sweep_is_4_to_20_with_and_without_stiffness():
    _, jobs = expand_jobs(["experiment=neighbor_sweep"])
    ns = sorted({int(o.split("=")[1]) for j in jobs for o in j if o.startswith("mesh.n_")})
    assert ns == list(range(4, 21))
    assert {o for j in jobs for o in j if o.startswith("method=")} == {
        "method=db_wos",
        "method=db_ws",
    }


def test_command_line_overrides_replace_experiment_values():
    _, jobs = expand_jobs(["experiment=paper_table1", "sequence=high_five", "method=db_ws,scmr"])
    assert jobs == [
        ["sequence=high_five", "method=db_ws", "experiment=paper_table1"],
        ["sequence=high_five", "method=scmr", "experiment=paper_table1"],
    ]


def test_paper_table1_repeats_three_times_at_2x():
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        run = parse_run_config(compose("config", overrides=["experiment=paper_table1"]))
    assert run.timing.repeats == 3 and run.target.scales == [2.0, 1.0]


def test_unknown_experiment_is_a_config_error():
    with pytest.raises(ConfigError, match="nonexistent"):
        expand_jobs(["experiment=nonexistent"])


def test_sweep_records_jobs_that_do_not_compose_and_goes_on(tmp_path):
    from mcmr.experiments.sweep import run_sweep

    s = run_sweep(["method=scmr", "solver.no_such_key=1,2"], tmp_path / "s", resume=False)
    assert (s.ok, s.failed) == (0, 2)
    for i in (0, 1):
        st = json.loads((tmp_path / "s" / str(i) / "status.json").read_text())
        assert st["status"] == "failed" and "solver.no_such_key" in st["error"]
