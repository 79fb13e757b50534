"""Input and resource limits (mcmr.core.limits): files, joints, frames, frame rates, paths,
memory."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from mcmr.core.errors import AsfAmcError, BvhError, ConfigError
from mcmr.core.limits import BASE_BYTES, BYTES_PER_FRAME_JOINT2, Limits, fit_window, solve_bytes
from mcmr.experiments.compose import compose_run_config
from mcmr.experiments.config import parse_run_config
from mcmr.experiments.pipeline import load_scene, run_to_dir
from mcmr.io.asf import parse_amc, read_asf, read_asf_amc
from mcmr.io.bvh import parse_bvh, read_bvh
from mcmr.io.data import locate
from mcmr.io.motion_file import LoadOptions, load_motion

REPO = Path(__file__).resolve().parents[1]
SEQ = {"name": "x", "characters": [{"name": "A", "file": "a.bvh"}]}


def wide_bvh(n_joints: int, frames: int = 2, frame_time: str = "0.0333333") -> str:
    """A root with ``n_joints`` rotating children, each with an end site."""
    body = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0", "CHANNELS 3 Xposition Yposition Zposition"]
    for k in range(n_joints):
        body += [f"JOINT k{k}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
        body += ["End Site", "{", "OFFSET 0 1 0", "}", "}"]
    row = " ".join(["0"] * (3 + 3 * n_joints))
    body += ["}", "MOTION", f"Frames: {frames}", f"Frame Time: {frame_time}"] + [row] * frames
    return "\n".join(body) + "\n"


def test_bvh_joint_limit_names_file_and_line():
    text = wide_bvh(30)  # 1 + 2 * 30 = 61 joints with the end sites
    assert len(parse_bvh(text, "w.bvh", Limits(max_joints=61)).names) == 61
    with pytest.raises(BvhError, match=r"w\.bvh:\d+: more than limits\.max_joints = 60"):
        parse_bvh(text, "w.bvh", Limits(max_joints=60))
    # The default allows a full-body capture with fingers but not a million-joint file.
    with pytest.raises(BvhError, match="limits.max_joints = 1000"):
        parse_bvh(wide_bvh(600), "w.bvh")


def test_bvh_frame_count_is_checked_at_the_header_line():
    text = wide_bvh(2).replace("Frames: 2", "Frames: 1000000000")
    line = text.splitlines().index("Frames: 1000000000") + 1
    with pytest.raises(BvhError, match=rf"w\.bvh:{line}: 1000000000 frames exceed limits\.max_f"):
        parse_bvh(text, "w.bvh")
    assert parse_bvh(wide_bvh(2, frames=5), "w.bvh", Limits(max_frames=5)).n_frames == 5
    with pytest.raises(BvhError, match="limits.max_frames = 4"):
        parse_bvh(wide_bvh(2, frames=5), "w.bvh", Limits(max_frames=4))


def test_bvh_frame_rate_limit():
    with pytest.raises(BvhError, match=r"1e\+06 frames/s, more than limits\.max_fps = 1000"):
        parse_bvh(wide_bvh(2, frame_time="0.000001"), "w.bvh")
    assert parse_bvh(wide_bvh(2, frame_time="0.001"), "w.bvh").fps == pytest.approx(1000.0)


def test_file_size_is_refused_before_reading(tmp_path):
    p = tmp_path / "big.bvh"
    p.write_text(wide_bvh(20))  # about 1.6 KiB
    size_kib = p.stat().st_size / 1024
    assert read_bvh(p, Limits(max_file_mb=2 * size_kib / 1024)).n_frames == 2
    with pytest.raises(BvhError, match=r"big\.bvh: .* MiB is larger than limits\.max_file_mb"):
        read_bvh(p, Limits(max_file_mb=0.5 * size_kib / 1024))
    with pytest.raises(BvhError, match="limits.max_file_mb"):  # through the loader's options
        load_motion(p, LoadOptions(limits=Limits(max_file_mb=0.5 * size_kib / 1024)))


def test_asf_amc_limits(data_dir, tmp_path):
    asf, amc = data_dir / "cmu_asf_amc/20.asf", data_dir / "cmu_asf_amc/20_11.amc"
    skel = read_asf(asf)
    n_bones = len(skel.bones)
    assert len(read_asf(asf, Limits(max_joints=n_bones + 1)).bones) == n_bones  # root + bones
    with pytest.raises(AsfAmcError, match=rf"20\.asf:\d+: more than limits\.max_joints = "
                       rf"{n_bones} joints \(the root and its bones\)"):  # fmt: skip
        read_asf(asf, Limits(max_joints=n_bones))
    text = amc.read_text()
    full = parse_amc(text, skel, "20_11.amc")
    with pytest.raises(AsfAmcError, match=r"20_11\.amc:\d+: more than limits\.max_frames = 10 "):
        parse_amc(text, skel, "20_11.amc", limits=Limits(max_frames=10))
    assert full.n_frames > 10
    with pytest.raises(AsfAmcError, match=r"20_11\.amc: 5000 frames/s is not in"):
        parse_amc(text, skel, "20_11.amc", fps=5000.0)
    with pytest.raises(AsfAmcError, match=r"20_11\.amc: .* MiB is larger than limits"):
        read_asf_amc(amc, limits=Limits(max_file_mb=0.01))


def test_resampling_may_not_exceed_the_frame_limit(tmp_path):
    p = tmp_path / "w.bvh"
    p.write_text(wide_bvh(2, frames=11, frame_time="0.1"))  # 1 s at 10 fps
    ok = load_motion(p, LoadOptions(fps=100.0, limits=Limits(max_frames=101)))
    assert ok.positions.shape[0] == 101
    with pytest.raises(ConfigError, match=r"w\.bvh: resampling 11 frames from 10 to 100 frames/s "
                       r"gives 101 frames, more than limits\.max_frames = 100"):  # fmt: skip
        load_motion(p, LoadOptions(fps=100.0, limits=Limits(max_frames=100)))
    with pytest.raises(ConfigError, match=r"w\.bvh: fps 5000 exceeds limits\.max_fps = 1000"):
        load_motion(p, LoadOptions(fps=5000.0))


@pytest.mark.parametrize(
    "over, match",
    [
        ({"limits": {"max_frames": -1}}, "limits.max_frames must be a number > 0"),
        ({"limits": {"memory_gb": float("nan")}}, "limits.memory_gb must be a number > 0"),
        ({"limits": {"max_frames": 50}, "sequence": {**SEQ, "loop_to": 100}},
         "sequence.loop_to = 100 exceeds limits.max_frames = 50"),
        ({"sequence": {**SEQ, "fps": 5000}}, "sequence.fps = 5000 exceeds limits.max_fps"),
        ({"sequence": {**SEQ, "characters": [{"name": "A", "file": "a.bvh", "source_fps": 2e3}]}},
         r"sequence.characters\[A\].source_fps = 2000 exceeds limits.max_fps"),
    ],
)  # fmt: skip
def test_limits_at_the_config_gate(over, match):
    with pytest.raises(ConfigError, match=match):
        parse_run_config({"sequence": SEQ, **over})


def test_the_command_lines_limits_are_the_schema_defaults():
    """conf/config.yaml states no limit (tests/test_architecture.py: every default once)."""
    from mcmr.experiments.compose import compose_run_config

    assert compose_run_config().limits == Limits()


def test_fit_window():
    lim = Limits(memory_gb=1.0)
    budget = 2**30
    assert fit_window(lim, 100, 40, None, 20).window is None  # ~0.3 GiB fits
    big = fit_window(lim, 4000, 40, None, 20)
    assert big.estimate_gb > 1.0 and big.window is not None
    assert solve_bytes(big.window, 40) <= budget < solve_bytes(big.window + 1, 40)
    assert "windows of" in big.message and "limits.memory_gb = 1" in big.message
    assert fit_window(lim, 4000, 40, 300, 20).window == 300  # an explicit window is kept
    with pytest.raises(ConfigError, match="even a window of 43 frames"):
        fit_window(lim, 4000, 2000, None, 20)


PER_AXIS = ("stiffness.weights.loose=[3.0,1.0,2.0]", "stiffness.weights.stiff=[10.0,5.0,8.0]")


@pytest.mark.parametrize(
    "kind, method, extra",
    [
        ("banded", "db_ws", ()),
        ("schur", "db_ws", ()),
        ("schur", "mcmr", ()),
        ("schur", "mcmr", PER_AXIS),
    ],
)
def test_memory_model_bounds_the_measured_peak(data_dir, kind, method, extra):
    """The estimate that decides the windowed fallback must not be below what a solve really
    allocates, and not far above it (a window chosen from it would be needlessly small).

    Measured by tracemalloc (NumPy's allocations; deterministic, unlike the RSS on this machine,
    where the same solve's growth read 224 MB alone and 36 MB inside the full suite): 546
    (banded), 222 (schur) and 305 (schur with mcmr's contact, floor and collision rows) bytes
    per frame and joint² at 400 and 800 frames, one estimate for both; 438 with per-axis
    stiffness (a factor per axis), estimated apart."""
    import tracemalloc

    from mcmr.experiments.pipeline import memory_kind, solve

    run = compose_run_config(
        f"data_dir={data_dir}", "sequence.loop_to=400", f"solver={kind}", f"method={method}",
        *extra,
    )  # fmt: skip
    assert memory_kind(run) == (kind + "_per_axis" if extra else kind)
    scene = load_scene(run.sequence, run.skeleton, run.data_dir)
    tracemalloc.start()
    try:
        solve(run, scene)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    n, m = scene.n_frames, scene.n_joints
    model = solve_bytes(n, m, memory_kind(run)) - BASE_BYTES
    assert 0.55 * model <= peak <= model, (peak / 1e6, model / 1e6)
    assert BYTES_PER_FRAME_JOINT2[memory_kind(run)] * n * m**2 == pytest.approx(model)


def test_job_switches_to_windows_over_the_memory_budget(data_dir, tmp_path, caplog):
    run = compose_run_config(f"data_dir={data_dir}", "limits.memory_gb=0.12")
    with caplog.at_level(logging.WARNING, logger="mcmr"):
        metrics = run_to_dir(run, tmp_path / "job")
    n = metrics["n_frames"]
    est = solve_bytes(n, 40, "schur") / 2**30  # DB-WS: solver.kind=auto solves with schur
    assert metrics["memory_estimate_gb"] == pytest.approx(est) and est > 0.12
    window = metrics["window"]
    assert 43 <= window < n and metrics["windows"] >= 2
    assert solve_bytes(window, 40, "schur") <= 0.12 * 2**30 < solve_bytes(window + 1, 40, "schur")
    assert f"solving in windows of {window} frames" in caplog.text
    saved = OmegaConf.load(tmp_path / "job/run_config.yaml")
    assert saved.solver.window == window  # the job's record says how it was solved
    assert json.loads((tmp_path / "job/metrics.json").read_text())["bone_err_max"] < 1e-6
    fits = run_to_dir(compose_run_config(f"data_dir={data_dir}"), tmp_path / "f")
    assert fits["window"] is None and "windows" not in fits


def test_relative_files_stay_in_the_data_directory(data_dir, tmp_path):
    with pytest.raises(ConfigError, match=r"sequence.characters\[A\].file: '../x.bvh' leaves"):
        locate("../x.bvh", data_dir, key="sequence.characters[A].file")
    with pytest.raises(ConfigError, match="leaves the data directory"):
        locate("cmu_cgspeed_mb2010/../../etc/passwd", data_dir)
    src = data_dir / "cmu_cgspeed_mb2010/20_11.bvh"
    assert locate(str(src.resolve()), tmp_path) == src.resolve()  # absolute: used as typed
    run = compose_run_config(
        f"data_dir={tmp_path}", "sequence.characters.0.file=../20_11.bvh", "sequence.stop=5"
    )
    (tmp_path.parent / "20_11.bvh").write_bytes(src.read_bytes())
    with pytest.raises(ConfigError, match=r"sequence.characters\[A\].file: '../20_11.bvh'"):
        load_scene(run.sequence, run.skeleton, run.data_dir, run.limits)


def test_joint_name_checks_are_linear_in_joints(tmp_path):
    """Parsing, renaming, selection and the skeleton's name index use sets and dicts: 4x the
    joints costs about 4x the time (a list scan per joint would cost 16x)."""
    opts = LoadOptions(limits=Limits(max_joints=10**6))
    times = []
    for n in (4000, 16000):
        p = tmp_path / f"w{n}.bvh"
        p.write_text(wide_bvh(n))
        best = np.inf
        for _ in range(2):
            t = time.perf_counter()
            m = load_motion(p, opts)
            [m.skeleton.index(name) for name in m.skeleton.names]
            best = min(best, time.perf_counter() - t)
        times.append(best)
        assert m.skeleton.n_joints == n + 1  # end sites dropped, rotating joints kept
    assert times[1] / times[0] < 9.0, times


def test_frames_times_joints_is_bounded_before_loading():
    """Each limit alone allows 1000 joints and 100,000 frames (17 GB once loaded, from a
    640 KB file of CHANNELS 0 joints): the product is checked at the Frames line."""
    body = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0", "CHANNELS 3 Xposition Yposition Zposition"]
    for k in range(998):
        body += [f"JOINT k{k}", "{", "OFFSET 0 1 0", "CHANNELS 0", "}"]
    body += ["}", "MOTION", "Frames: 100000", "Frame Time: 0.01"]
    text = "\n".join(body) + "\n"
    line = len(body) - 1
    with pytest.raises(BvhError, match=rf"w\.bvh:{line}: 100000 frames x 999 joints need about "
                       r"18\.6 GiB to load, more than limits\.memory_gb = 4"):  # fmt: skip
        parse_bvh(text, "w.bvh")
    short = text.replace("Frames: 100000", "Frames: 2") + "0 0 0\n0 0 0\n"
    assert parse_bvh(short, "w.bvh").n_frames == 2


def test_resampling_is_bounded_by_memory_too(tmp_path):
    p = tmp_path / "w.bvh"
    p.write_text(wide_bvh(40, frames=101, frame_time="0.1"))  # 10 s
    with pytest.raises(ConfigError, match=r"resampled to 1000 frames/s, 10001 frames x 81 joints"):
        load_motion(p, LoadOptions(fps=1000.0, limits=Limits(memory_gb=0.1)))


def test_parallel_windows_share_the_budget():
    lim = Limits(memory_gb=1.0)
    one = fit_window(lim, 4000, 40, None, 20, n_jobs=1).window
    two = fit_window(lim, 4000, 40, None, 20, n_jobs=2).window
    assert solve_bytes(two, 40) <= 2**30 / 2 < solve_bytes(two + 1, 40) and two < one
    with pytest.raises(ConfigError, match="shared by solver.n_jobs = 64"):
        fit_window(lim, 4000, 40, None, 20, n_jobs=64)


def test_sweep_jobs_with_other_limits_do_not_share_a_loaded_scene(data_dir, tmp_path):
    """The scene cache of an in-process sweep is keyed by the limits too: a job with a
    tighter limit must not reuse the scene a looser job loaded."""
    from mcmr.experiments.sweep import run_sweep

    s = run_sweep(
        [f"data_dir={data_dir}", "sequence.stop=50", "solver.morph_steps=2",
         "limits.max_frames=100000,10"],
        tmp_path / "sw", False, "limits",
    )  # fmt: skip
    assert (s.ok, s.failed) == (1, 1)
    st = [json.loads(p.read_text()) for p in sorted((tmp_path / "sw").glob("*/status.json"))]
    failed = [x for x in st if x["status"] == "failed"]
    assert "exceed limits.max_frames = 10" in failed[0]["error"]
