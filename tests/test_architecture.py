"""The layout is the architecture (README "Layout"): folders are layers, imports flow one way.

The layers contract is import-linter's (``[tool.importlinter]`` in pyproject.toml); these tests
run it, show that it catches a violation, and check what it does not: no import circle at all
(also inside a layer, and through imports inside functions), and a short top level.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

REPO = Path(__file__).resolve().parents[1]
LINT = [sys.executable, "-c", "from importlinter.cli import lint_imports_command as c; c()"]


def _lint(cwd: Path, pythonpath: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*LINT, "--config", str(REPO / "pyproject.toml"), "--no-cache"],
        cwd=cwd,
        env={"PYTHONPATH": str(pythonpath), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_every_layer_imports_only_the_layers_below_it(tmp_path):
    r = _lint(tmp_path, REPO)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1 kept, 0 broken" in r.stdout


def test_an_import_from_a_lower_layer_to_a_higher_one_breaks_the_contract(tmp_path):
    """The deliberate violation: the data model importing the command line."""
    shutil.copytree(REPO / "mcmr", tmp_path / "mcmr", ignore=shutil.ignore_patterns("__pycache__"))
    skel = tmp_path / "mcmr" / "core" / "skeleton.py"
    skel.write_text(skel.read_text() + "\n\ndef _bad():\n    import mcmr.cli  # noqa\n")
    r = _lint(tmp_path, tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "0 kept, 1 broken" in r.stdout
    assert "mcmr.core.skeleton -> mcmr.cli" in r.stdout


def _cycles(graph) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iteratively)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found = []
    for root in sorted(graph.modules):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph.find_modules_directly_imported_by(w)))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


def test_no_import_circle_anywhere():
    assert _cycles(grimp.build_graph("mcmr")) == []


def test_the_cycle_finder_finds_a_circle():
    class G:
        modules = {"a", "b", "c", "d"}
        edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}

        def find_modules_directly_imported_by(self, m):
            return self.edges.get(m, set())

    assert _cycles(G()) == [["a", "b", "c"]]


def test_the_top_level_is_short_and_names_are_not_confusable():
    flat = sorted(p.name for p in (REPO / "mcmr").glob("*.py"))
    assert len(flat) <= 12, flat
    folders = {p.name for p in (REPO / "mcmr").iterdir() if p.is_dir() and p.name[0] != "_"}
    names = {Path(f).stem for f in flat} | folders
    # no name is another plus a plural 's' (solve/solvers, scene/scenes)
    assert not [n for n in names if n.endswith("s") and n[:-1] in names]
    assert not [n for n in names if n.endswith("rs") and n[:-2] in names]


@pytest.mark.parametrize(
    "params, task",
    [
        ({}, ["method=db_ws,mcmr", "target.scales=[1.5,1.0],[2.0,1.0]", "sequence=high_five"]),
        ({"method": "db_ws,srp_ws", "mesh.n_neighbors": "8,12,16"}, ["method=mcmr", "+a=1,2"]),
        ({"sequence": "a,b"}, ["x=range(1,4)", "y=choice(p,q)", "~z", "w=null"]),
    ],
)
def test_sweeps_expand_as_hydras_basic_sweeper_expands_them(params, task):
    """mcmr's expansion (public override parser only) against the basic sweeper's own."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from mcmr.experiments.sweep import _expand

    conf = [f"{k}={v}" for k, v in params.items()] + task
    theirs = BasicSweeper.split_arguments(OverridesParser.create().parse_overrides(conf), None)[0]
    assert _expand(params, task) == theirs


def test_no_hydra_internals_and_one_module_level_hydra_main():
    sources = {p: p.read_text() for p in (REPO / "mcmr").rglob("*.py")}
    assert not [p for p, s in sources.items() if "hydra._internal" in s]
    mains = [p for p, s in sources.items() if "@hydra.main" in s]
    assert mains == [REPO / "mcmr" / "experiments" / "app.py"]
    assert "\n@hydra.main(" in sources[mains[0]]  # at module level
    assert not [p for p, s in sources.items() if "sys.argv =" in s]


# ---- every default stated once -------------------------------------------------------------

IDENTITY = {"name", "label"}  # a method file's own name and label are not defaults


def _restated(node: dict, base: dict, where: str) -> list[str]:
    """Keys of ``node`` (a config file's, nested dicts followed) equal to ``base``'s value."""
    out = []
    for k, v in node.items():
        if k == "defaults" or k not in base:
            continue
        if isinstance(v, dict) and isinstance(base[k], dict) and v:
            out += _restated(v, base[k], f"{where}.{k}")
        elif v == base[k]:
            out.append(f"{where}.{k} = {v!r}")
    return out


def _plain(path: Path) -> dict:
    from omegaconf import OmegaConf

    node = OmegaConf.to_container(OmegaConf.load(path), resolve=False)
    return node or {}


def test_no_config_file_restates_a_schema_default():
    """The defaults live in the schema dataclasses (mcmr.experiments.config.RunConfig, which
    conf/config.yaml extends, and the Method, SolverConfig, MetricsSpec, Limits it holds); a
    file states a choice or a difference, never the default again."""
    import dataclasses

    from omegaconf import OmegaConf

    from mcmr.experiments.config import RunConfig
    from mcmr.model.methods import Method, _method_node

    schema = OmegaConf.to_container(OmegaConf.structured(RunConfig))
    conf = REPO / "conf"
    found = _restated(_plain(conf / "config.yaml"), schema, "config.yaml")
    for group in ("solver", "mesh", "metrics", "stiffness"):
        for f in sorted((conf / group).glob("*.yaml")):
            found += _restated(_plain(f), schema[group], f"{group}/{f.name}")
    defaults = {f.name: f.default for f in dataclasses.fields(Method)}
    for f in sorted((conf / "method").glob("*.yaml")):
        node = _plain(f)
        parents = [e for e in node.get("defaults", []) if isinstance(e, str) and e != "_self_"]
        base = dict(defaults)
        for p in parents:
            base.update(_method_node(p)[0])
        base = {k: list(v) if isinstance(v, tuple) else v for k, v in base.items()}
        own = {k: v for k, v in node.items() if k not in IDENTITY}
        found += _restated(own, base, f"method/{f.name}")
    assert found == []


def test_the_restated_check_finds_a_restated_default():
    schema = {"solver": {"w_acc": 0.2, "tol": 1e-6}, "limits": {"max_frames": 100000}}
    node = {"solver": {"w_acc": 0.2, "tol": 1e-5}, "limits": {"max_frames": 100000}}
    assert _restated(node, schema, "f") == ["f.solver.w_acc = 0.2", "f.limits.max_frames = 100000"]


def test_library_and_command_line_settings_agree():
    """What the library uses without Hydra is what `mcmr run` composes."""
    from mcmr.core.limits import Limits
    from mcmr.experiments.compose import compose_run_config
    from mcmr.experiments.config import MetricsConfig, StiffnessConfig
    from mcmr.model.methods import METHODS, get_method
    from mcmr.optimize import SolverConfig

    run = compose_run_config()
    assert run.solver == SolverConfig() and run.limits == Limits()
    assert run.metrics == MetricsConfig() and run.stiffness == StiffnessConfig()
    assert compose_run_config("solver=banded").solver == SolverConfig(
        kind="banded", inexact_rtol=None
    )
    assert compose_run_config("solver=schur").solver == SolverConfig(kind="schur")
    for m in METHODS:
        assert compose_run_config(f"method={m}").method == get_method(m)


# ---- plug-in points ------------------------------------------------------------------------


def test_a_new_capture_format_is_one_reader(data_dir, tmp_path):
    """A reader registered for a suffix is all a format needs: a scene read through it is the
    scene the BVH reader gives (here the same files under another suffix)."""
    import dataclasses
    import shutil

    import numpy as np

    from mcmr.core.errors import ConfigError
    from mcmr.experiments.compose import compose_run_config
    from mcmr.experiments.pipeline import load_scene
    from mcmr.io.bvh import read_bvh
    from mcmr.io.readers import READERS, register_reader

    run = compose_run_config(f"data_dir={data_dir}", "sequence.stop=20")
    chars = []
    for c in run.sequence.characters:  # the same files under another suffix
        mine = tmp_path / Path(c.file).with_suffix(".mine").name
        shutil.copy(Path(data_dir) / c.file, mine)
        chars.append(dataclasses.replace(c, file=str(mine.resolve())))
    mine = dataclasses.replace(run, sequence=dataclasses.replace(run.sequence, characters=chars))
    with pytest.raises(
        ConfigError, match=r"unknown motion file type '\.mine' \(readers: \.amc, \.bvh"
    ):
        load_scene(mine.sequence, mine.skeleton, mine.data_dir)

    register_reader(".mine")(lambda path, limits, quote, fps: read_bvh(path, limits, quote))
    try:
        got = load_scene(mine.sequence, mine.skeleton, mine.data_dir)
    finally:
        del READERS[".mine"]
    want = load_scene(run.sequence, run.skeleton, run.data_dir)
    np.testing.assert_array_equal(got.positions, want.positions)
    assert got.joint_names == want.joint_names
