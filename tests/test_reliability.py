"""Reliability round three (issue 21): nothing outside its folder, nothing injected, names that
are what they look like, a report of a sweep where nothing finished."""

import contextlib
import json

import numpy as np
import pytest
from helpers import mcmr
from hypothesis import given, settings
from hypothesis import strategies as st
from test_report import _job, _metrics

from mcmr.core.errors import ConfigError
from mcmr.experiments.compose import compose_run_config
from mcmr.experiments.config import CharacterFile
from mcmr.experiments.user_sequences import add_sequence
from mcmr.report.build import write_report
from mcmr.report.collect import collect

ESCAPE = "x/../../../../pwn"
SCRIPT = "x'><img src=x onerror=alert(1)>"


def _files(root):
    return {p for p in root.rglob("*") if p.is_file()}


@pytest.mark.parametrize("name", [ESCAPE, "a.b", "duel\n", ""])
def test_sequence_name_must_be_a_safe_name(name):
    with pytest.raises(ConfigError, match="sequence.name"):
        compose_run_config(f"sequence.name={json.dumps(name)}")


@pytest.mark.parametrize("name", [ESCAPE, SCRIPT])
def test_report_writes_nothing_outside_its_folder_and_injects_nothing(tmp_path, name):
    """A hand-edited metrics.json whose sequence is a path or markup: the job is refused (named
    in the report), no file lands outside the report folder, report.html holds no live tag."""
    root = tmp_path / "a" / "b" / "c" / "sweep"
    _job(root, 0, "ok", _metrics("high_five", "db_ws", 0.001, 0.01, 12.0))
    _job(root, 1, "ok", _metrics(name, "db_ws", 0.001, 0.01, 12.0))
    before = _files(tmp_path)
    out = root / "report"
    write_report([root], out)
    outside = {p for p in _files(tmp_path) - before if out not in p.parents}
    assert outside == set()
    df = collect(root)
    bad = df[df["job"] == "1"].iloc[0]
    assert bad["status"] == "incomplete" and "sequence" in bad["error"]
    page = (out / "report.html").read_text()
    assert "<img src=x" not in page and "onerror=alert(1)>" not in page


def test_report_of_a_sweep_where_no_job_finished(tmp_path):
    """Every job failed, was killed or left a corrupt metrics.json: the report lists them."""
    root = tmp_path / "sweep"
    _job(root, 0, "failed", overrides=["sequence=high_five", "method=db_ws"], error="it broke")
    _job(root, 1, "running", overrides=["sequence=high_five", "method=mcmr"])
    (root / "2").mkdir()
    (root / "2" / "status.json").write_text(json.dumps({"status": "ok", "overrides": []}))
    (root / "2" / "metrics.json").write_text("{not json")
    m = _metrics("high_five", "srp_ws", 0.001, 0.01, 12.0)
    m["n_frames"] = "many"
    _job(root, 3, "ok", m)
    r = mcmr("report", str(root), "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    assert "0 ok, 1 failed, 3 incomplete" in r.stdout
    text = (tmp_path / "o" / "report.md").read_text()
    assert "it broke" in text and "n_frames" in text


@pytest.mark.parametrize("name", ["duel\n", "duel\r", "du el"])
def test_names_with_a_trailing_newline_are_refused(tmp_path, name):
    bvh = tmp_path / "a.bvh"
    bvh.write_text("HIERARCHY\n")
    with pytest.raises(ConfigError, match="name"):
        add_sequence(name, [str(bvh), str(bvh)], tmp_path / "conf")
    with pytest.raises(ConfigError, match="name"):
        add_sequence("duel", [str(bvh), str(bvh)], tmp_path / "conf", characters=[name, "B"])
    with pytest.raises(ConfigError, match="name"):
        CharacterFile(name=name, file="a.bvh").validate()
    assert not (tmp_path / "conf").exists() or not any((tmp_path / "conf").rglob("*"))


@pytest.mark.parametrize(
    "override, key",
    [
        ("sequence.fps=nan", "sequence.fps"),
        ("sequence.fps=inf", "sequence.fps"),
        ("sequence.unit=nan", "sequence.unit"),
        ("sequence.unit=inf", "sequence.unit"),
        ("skeleton.floor_height=nan", "skeleton.floor_height"),
        ("sequence.contact_threshold=nan", "sequence.contact_threshold"),
    ],
)
def test_nan_and_inf_are_refused_naming_the_key(override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        compose_run_config(override)


@pytest.mark.parametrize("unit", ["nan", "inf", "-1"])
def test_export_refuses_a_unit_that_is_not_a_finite_positive_number(data_dir, tmp_path, unit):
    job = tmp_path / "job"
    r = mcmr("run", "method=db_ws", "sequence.stop=20", "solver.morph_steps=2",
             f"hydra.run.dir={job}", env={"MCMR_DATA_DIR": str(data_dir)})  # fmt: skip
    assert r.returncode == 0, r.stderr
    r = mcmr("export", str(job), "--out", str(tmp_path / "x"), "--unit", unit)
    assert r.returncode != 0 and "unit" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "x").exists() or not any((tmp_path / "x").iterdir())


def test_sequence_add_refuses_an_infinite_rate(tmp_path):
    bvh = tmp_path / "a.bvh"
    bvh.write_text("HIERARCHY\n")
    for fps in (float("inf"), float("nan")):
        with pytest.raises(ConfigError, match="fps"):
            add_sequence("duel", [str(bvh), str(bvh)], tmp_path / "conf", fps=fps)


def _solved(data_dir, job):
    r = mcmr("run", "method=db_ws", "sequence.stop=20", "solver.morph_steps=2",
             f"hydra.run.dir={job}", env={"MCMR_DATA_DIR": str(data_dir)})  # fmt: skip
    assert r.returncode == 0, r.stderr
    return job


def test_a_killed_job_leaves_nothing_that_passes_for_its_result(data_dir, tmp_path):
    """A job starting in a folder that held an earlier job removes the earlier metrics and
    positions once it says 'running'; a reader refuses a folder whose status is not ok."""
    from mcmr.experiments.jobs import run_job
    from mcmr.runs.jobdir import read_outputs

    job = _solved(data_dir, tmp_path / "job")
    assert (job / "retargeted.npz").is_file() and (job / "metrics.json").is_file()
    # the new job is killed right after it starts: its status stays 'running'
    (job / "status.json").write_text(json.dumps({"status": "running", "overrides": []}))
    with pytest.raises(Exception, match="has not finished"):
        read_outputs(job)
    r = mcmr("view", str(job), "--out", str(tmp_path / "v.html"))
    assert r.returncode != 0 and "has not finished" in r.stderr and "Traceback" not in r.stderr
    # a job that starts clears the earlier outputs before it computes anything
    run_job(None, job, ["x=1"], config_error=ConfigError("stop here"))
    assert not (job / "retargeted.npz").exists() and not (job / "metrics.json").exists()


def test_resume_needs_the_positions_not_only_the_metrics(data_dir, tmp_path):
    from mcmr.experiments.jobs import is_complete

    job = _solved(data_dir, tmp_path / "job")
    overrides = json.loads((job / "metrics.json").read_text())["overrides"]
    assert is_complete(job, overrides)
    (job / "retargeted.npz").unlink()
    assert not is_complete(job, overrides)
    df = collect(tmp_path)
    row = df.iloc[0]
    assert row["status"] == "incomplete" and "retargeted.npz" in row["error"]


def test_a_byte_order_mark_or_utf16_text_reads_as_the_same_file(data_dir, tmp_path):
    from mcmr.io.bvh import read_bvh

    raw = (data_dir / "cmu_cgspeed_mb2010" / "20_11.bvh").read_bytes()
    want = read_bvh(data_dir / "cmu_cgspeed_mb2010" / "20_11.bvh")
    text = raw.decode("ascii")
    for name, data in (("bom.bvh", b"\xef\xbb\xbf" + raw), ("u16.bvh", text.encode("utf-16"))):
        (tmp_path / name).write_bytes(data)
        got = read_bvh(tmp_path / name)
        assert got.names == want.names
        np.testing.assert_array_equal(got.frames, want.frames)
    (tmp_path / "u16le.bvh").write_bytes(text.encode("utf-16-le"))  # no byte-order mark
    with pytest.raises(Exception, match="UTF-16"):
        read_bvh(tmp_path / "u16le.bvh")


def test_an_asf_with_a_byte_order_mark_reads(data_dir, tmp_path):
    from mcmr.io.asf import read_asf

    src = data_dir / "cmu_asf_amc" / "20.asf"
    (tmp_path / "20.asf").write_bytes(b"\xef\xbb\xbf" + src.read_bytes())
    got, want = read_asf(tmp_path / "20.asf"), read_asf(src)
    assert list(got.bones) == list(want.bones) and got.length_unit == want.length_unit


def test_another_subjects_skeleton_is_not_used_silently(data_dir, tmp_path):
    import shutil

    from mcmr.io.asf import find_asf

    src = data_dir / "cmu_asf_amc"
    shutil.copy(src / "60_01.amc", tmp_path / "60_01.amc")
    shutil.copy(src / "20.asf", tmp_path / "20.asf")
    with pytest.raises(ConfigError, match="subject 20's, not 60's"):
        find_asf(tmp_path / "60_01.amc")
    (tmp_path / "20.asf").rename(tmp_path / "skeleton.asf")  # a name that claims no subject
    assert find_asf(tmp_path / "60_01.amc") == tmp_path / "skeleton.asf"


def _copy_tree(data_dir, dest):
    import shutil

    shutil.copytree(data_dir, dest)
    return dest


def test_a_tampered_file_in_fetch_from_installs_nothing(data_dir, tmp_path):
    from mcmr.cli import main
    from mcmr.io.data import MANIFEST

    src = _copy_tree(data_dir, tmp_path / "src")
    last = src / MANIFEST[-1].path  # the fetch reaches it after every other file
    last.write_bytes(last.read_bytes()[:-10] + b"0123456789")
    dest = tmp_path / "dest"
    assert main(["data", "fetch", "--from", str(src), "--data-dir", str(dest)]) == 1
    assert not dest.exists() or not [p for p in dest.rglob("*") if p.is_file()]


def test_file_system_errors_are_messages_not_tracebacks(data_dir, tmp_path):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "d" / "cmu_cgspeed_mb2010" / "18_01.bvh").mkdir(parents=True)
    cases = [
        (["data", "fetch", "--from", str(data_dir), "--data-dir", str(tmp_path / "d")],
         "is a directory, not a file"),
        (["data", "fetch", "--from", str(data_dir), "--data-dir", str(tmp_path / "afile")],
         "is a file, not a directory"),
        (["run", "method=db_ws", "sequence.stop=20", f"hydra.run.dir={tmp_path / 'afile' / 'x'}"],
         "is a file, not a directory"),
    ]  # fmt: skip
    for args, msg in cases:
        r = mcmr(*args, env={"MCMR_DATA_DIR": str(data_dir)})
        assert r.returncode == 1 and msg in r.stderr and "Traceback" not in r.stderr, args


def test_a_file_with_no_frames_says_so(tmp_path):
    from mcmr.body.joints import JointSelection
    from mcmr.core.errors import McmrError
    from mcmr.io.motion_file import LoadOptions, load_motion

    bvh = tmp_path / "f0.bvh"
    bvh.write_text(
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition "
        "Zrotation Yrotation Xrotation\n JOINT A\n {\n  OFFSET 0 1 0\n  CHANNELS 3 Zrotation "
        "Yrotation Xrotation\n  End Site\n  {\n   OFFSET 0 1 0\n  }\n }\n}\nMOTION\nFrames: 0\n"
        "Frame Time: 0.0333\n"
    )
    for drop in (False, True):
        with pytest.raises(McmrError, match="no motion frames"):
            load_motion(bvh, LoadOptions(drop_first_frame=drop), JointSelection())


def test_report_of_a_file_says_it_is_a_file(tmp_path):
    (tmp_path / "f").write_text("x")
    r = mcmr("report", str(tmp_path / "f"))
    assert r.returncode == 1 and "is a file" in r.stderr


def test_sequence_add_takes_absolute_paths_as_mcmr_run_does(data_dir, tmp_path):
    f = str(data_dir.resolve() / "cmu_cgspeed_mb2010" / ".." / "cmu_cgspeed_mb2010" / "20_11.bvh")
    path = add_sequence("abs", [f, f], tmp_path / "conf")
    assert path.is_file()
    with pytest.raises(ConfigError, match="leaves the data directory"):
        add_sequence("rel", ["../x.bvh", "../x.bvh"], tmp_path / "conf")


def test_absurd_asf_amc_values_are_bounded_like_bvh_values(data_dir, tmp_path):
    import shutil

    from mcmr.core.errors import AsfAmcError
    from mcmr.io.asf import read_asf, read_asf_amc

    src = data_dir / "cmu_asf_amc"
    asf = (src / "20.asf").read_text()
    bad = asf.replace("length 2.41801", "length 1e300", 1)
    assert bad != asf
    (tmp_path / "20.asf").write_text(bad)
    with pytest.raises(AsfAmcError, match=r"beyond \+-1e\+09"):
        read_asf(tmp_path / "20.asf")
    shutil.copy(src / "20.asf", tmp_path / "20.asf")
    lines = (src / "20_11.amc").read_text().splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("root"))
    lines[i] = "root 1e15 0 0 0 0 0"
    (tmp_path / "20_11.amc").write_text("\n".join(lines) + "\n")
    with pytest.raises(AsfAmcError, match=r"beyond \+-1e\+09"):
        read_asf_amc(tmp_path / "20_11.amc")


def test_a_bvh_whose_offsets_are_all_zero_says_so(tmp_path):
    from mcmr.io.motion_file import read_motion_data

    bvh = tmp_path / "zero.bvh"
    bvh.write_text(
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition "
        "Zrotation Yrotation Xrotation\n JOINT A\n {\n  OFFSET 0 0 0\n  CHANNELS 3 Zrotation "
        "Yrotation Xrotation\n  End Site\n  {\n   OFFSET 0 0 0\n  }\n }\n}\nMOTION\nFrames: 1\n"
        "Frame Time: 0.0333\n0 0 0 0 0 0 0 0 0\n"
    )
    with pytest.raises(ConfigError, match="OFFSET is zero"):
        read_motion_data(bvh)


def test_mesh_deduplication_does_not_overflow_at_absurd_units(recwarn):
    from mcmr.model.mesh import delaunay_edges

    rng = np.random.default_rng(1)
    p = rng.uniform(-1, 1, (20, 3))
    p[5] = p[4]  # coincident joints (a zero offset)
    want = delaunay_edges(p)
    got = delaunay_edges(p * 1e10)  # 1e10 m / 1e-9 m beyond int64
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    assert {tuple(e) for e in got} == {tuple(e) for e in want}


@contextlib.contextmanager
def held_by_another_process(folder):
    """``folder``'s lock held by a child process for the block; yields the child's pid."""
    import subprocess
    import sys

    code = (
        "import sys, time; from mcmr.io.locks import folder_lock\n"
        f"with folder_lock({str(folder)!r}, 'job'):\n    print('held', flush=True); time.sleep(60)"
    )
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        yield holder.pid
    finally:
        holder.kill()
        holder.wait()


def test_a_job_another_process_runs_is_left_alone(tmp_path):
    """A job whose folder is locked is not run: its in-flight temporary file and its status
    stay as the other process left them (before the lock, the second job deleted the first's
    .part file and the first then deleted its own finished outputs)."""
    from mcmr.experiments.jobs import run_job

    job = tmp_path / "0"
    job.mkdir()
    (job / "status.json").write_text(json.dumps({"status": "running", "overrides": []}))
    (job / "retargeted.npz.abc.part").write_bytes(b"in flight")
    with held_by_another_process(job):
        out = run_job(None, job, [], config_error=ConfigError("must not run"))
    assert out.status == "busy" and "in use by job, pid" in out.error and str(job) in out.error
    assert (job / "retargeted.npz.abc.part").read_bytes() == b"in flight"
    assert json.loads((job / "status.json").read_text())["status"] == "running"
    # once the other process is done, the job runs
    assert run_job(None, job, [], config_error=ConfigError("now it runs")).status == "failed"


def test_a_sweep_in_a_locked_folder_writes_nothing(tmp_path):
    from mcmr.experiments.sweep import run_sweep
    from mcmr.io.locks import BusyError

    with held_by_another_process(tmp_path) as pid, pytest.raises(BusyError, match=f"pid {pid}"):
        run_sweep(["method=db_ws"], tmp_path)
    assert not (tmp_path / "multirun.yaml").exists() and not (tmp_path / "0").exists()


def test_two_sweeps_on_one_folder_run_each_job_once(data_dir, tmp_path):
    """Two `mcmr run -m ... resume=true` on one sweep folder: the second is refused at once with
    a message naming the folder and the first process, and runs nothing; the first solves every
    job alone."""
    import subprocess
    import sys
    import time

    sweep = tmp_path / "sweep"
    args = ["run", "-m", "method=db_ws", "sequence.stop=30", "solver.morph_steps=2,3,4,5",
            "resume=true", f"hydra.sweep.dir={sweep}"]  # fmt: skip
    env = {**__import__("os").environ, "MCMR_DATA_DIR": str(data_dir)}
    first = subprocess.Popen(
        [sys.executable, "-m", "mcmr.cli", *args], env=env, stderr=subprocess.PIPE, text=True
    )
    try:
        t0 = time.monotonic()
        lock = sweep / ".mcmr.lock"  # says its owner while it is held
        while not (lock.is_file() and lock.stat().st_size):  # the first holds the sweep lock
            assert first.poll() is None and time.monotonic() - t0 < 120, "first sweep ended"
            time.sleep(0.05)
        second = mcmr(*args, env={"MCMR_DATA_DIR": str(data_dir)})
        assert first.poll() is None, "the first sweep ended before the second was refused"
    finally:
        err = first.communicate(timeout=600)[1]
    assert second.returncode == 1 and "Traceback" not in second.stderr
    assert f"{sweep}: in use by sweep (mcmr run -m), pid " in second.stderr
    assert "sweep finished" not in second.stderr  # it launched no job
    assert first.returncode == 0, err
    assert "sweep finished: 4 ok, 0 failed, 0 incomplete" in err
    # every job has one run: its metrics were written once, by the first process
    for i in range(4):
        st = json.loads((sweep / str(i) / "status.json").read_text())
        assert st["status"] == "ok"


@pytest.mark.parametrize(
    "kind, message",
    [
        ("junk lines", r"junk\.bvh:1: expected 'HIERARCHY'"),
        ("blank lines", r"junk\.bvh: unexpected end of file, expected HIERARCHY"),
        ("one long line", r"junk\.bvh:1: line longer than \d+ characters"),
        ("junk after the frames", r"junk\.bvh:1010: more rows than the 1000 frames declared"),
    ],
)
def test_a_64_mb_junk_file_is_refused_at_its_first_bad_line_in_little_memory(
    junk_bvh, kind, message
):
    """Files are streamed: nothing is held whole or split into all its lines before a check
    (the time is measured in benchmarks/test_bench_io.py)."""
    import tracemalloc

    from mcmr.core.errors import BvhError
    from mcmr.io.bvh import read_bvh

    path = junk_bvh(kind)
    tracemalloc.start()
    try:
        with pytest.raises(BvhError, match=message):
            read_bvh(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6, f"{peak / 1e6:.0f} MB"


@pytest.mark.parametrize(
    "body, message",
    [
        (b"junk line of text\n" * (16 * 2**20 // 18), r"20_90\.amc:1: expected a frame number"),
        (b":FULLY-SPECIFIED\n" + b"\n" * 16 * 2**20, r"20_90\.amc:1: no frames"),
        (b"1\n" + b"root 1 2 3 4 5 6\n" * (16 * 2**20 // 17), r"20_90\.amc:3: bone 'root' listed"),
    ],
)
def test_a_16_mib_junk_amc_is_refused_in_little_memory(data_dir, tmp_path, body, message):
    import shutil
    import tracemalloc

    from mcmr.core.errors import AsfAmcError
    from mcmr.io.asf import read_asf_amc

    shutil.copy(data_dir / "cmu_asf_amc" / "20.asf", tmp_path / "20.asf")
    (tmp_path / "20_90.amc").write_bytes(body)
    tracemalloc.start()
    try:
        with pytest.raises(AsfAmcError, match=message):
            read_asf_amc(tmp_path / "20_90.amc")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6, f"{peak / 1e6:.0f} MB"  # was 2.3 GB


PIECES = ["a", "b c", " ", "\t", "\n", "\r", "\r\n", "#", "\x0c", "\u2028", "\x85", "é", "1.5"]


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(PIECES), max_size=60), st.lists(st.integers(1, 7), max_size=20))
def test_streamed_lines_are_the_lines_of_the_whole_text(pieces, cuts):
    """However the text is cut into chunks, the streamed lines and their numbers are those of
    str.splitlines on the whole text (blank lines counted, comments dropped)."""
    from mcmr.core.errors import BvhError
    from mcmr.io.text import TextLines

    text = "".join(pieces)
    chunks, i = [], 0
    for c in cuts:
        chunks.append(text[i : i + c])
        i += c
    chunks.append(text[i:])
    for comment in (None, "#"):
        got = []
        lines = TextLines(chunks, "t", BvhError, comment)
        while (item := lines.next()) is not None:
            got.append(item)
        cut = (lambda s: s.split("#", 1)[0]) if comment else (lambda s: s)
        want = [(k + 1, cut(s).strip()) for k, s in enumerate(text.splitlines()) if cut(s).strip()]
        assert got == want


def test_streamed_decoding_keeps_characters_cut_by_chunks(tmp_path, monkeypatch):
    """UTF-8 characters split across reads, a Latin-1 file, a UTF-8 byte-order mark and a
    UTF-16 file read as the whole file decoded at once."""
    import mcmr.io.text as text
    from mcmr.core.errors import BvhError

    monkeypatch.setattr(text, "CHUNK_BYTES", 3)
    monkeypatch.setattr(text, "_SNIFF", 2)
    words = "Hüfte Knöchel ÉPAULE\r\nline two\rthree\n"
    for data, want in [
        (words.encode("utf-8"), words),
        (b"\xef\xbb\xbf" + words.encode("utf-8"), words),
        (words.encode("latin-1"), words),
        (words.encode("utf-16"), words),
    ]:
        (tmp_path / "f.bvh").write_bytes(data)
        with text.open_text(tmp_path / "f.bvh", 1000, BvhError) as lines:
            got = []
            while (item := lines.next()) is not None:
                got.append(item[1])
        assert got == [s.strip() for s in want.splitlines()], data


def test_lines_of_files_outside_the_data_directory_are_not_quoted(tmp_path):
    """A file reached through a link out of the data directory is not echoed into the error
    (nor into status.json or a report); lines of files inside it are quoted, cut at 40
    characters."""
    import os

    from mcmr.core.errors import BvhError
    from mcmr.experiments.pipeline import load_scene

    data = tmp_path / "data"
    data.mkdir()
    (tmp_path / "secret.txt").write_text("root:x:0:0:secret line of another file\n")
    os.symlink(tmp_path / "secret.txt", data / "linked.bvh")
    (data / "own.bvh").write_text("the first line of an own file, long enough to be cut\n")
    cut = "'the first line of an own file, long enou'..."
    for name, shown in (("linked.bvh", "(a line not shown"), ("own.bvh", cut)):
        run = compose_run_config(
            f"data_dir={data}",
            f"sequence.characters=[{{name: A, file: {name}}},{{name: B, file: {name}}}]",
        )
        with pytest.raises(BvhError) as e:
            load_scene(run.sequence, run.skeleton, run.data_dir)
        assert f"{name}:1: expected 'HIERARCHY', got {shown}" in str(e.value)
        assert "secret" not in str(e.value)


def test_the_holder_of_a_folder_may_lock_it_again(tmp_path):
    """A job whose folder is its sweep's (hydra.sweep.subdir=.) and reproduce --out X --work X
    ran before the lock; the process holding a folder must not refuse itself."""
    from mcmr.io.locks import folder_lock, is_locked_elsewhere

    with folder_lock(tmp_path, "sweep"), folder_lock(tmp_path / ".", "job"):
        assert is_locked_elsewhere(tmp_path) is None  # this process holds it
    with folder_lock(tmp_path, "again"):  # released once the outer block ends
        pass


def test_a_folder_that_cannot_be_written_is_a_failed_job_not_a_traceback(tmp_path):
    from mcmr.experiments.jobs import run_job

    job = tmp_path / "j"
    (job / ".mcmr.lock").mkdir(parents=True)  # the lock file cannot be created
    out = run_job(None, job, [], config_error=ConfigError("x"))
    assert out.status == "failed" and "IsADirectoryError" in out.error


def test_the_skeleton_beside_an_amc_is_not_quoted_through_a_link_out(data_dir, tmp_path):
    import os
    import shutil

    from mcmr.core.errors import AsfAmcError
    from mcmr.experiments.pipeline import load_scene

    data = tmp_path / "data"
    data.mkdir()
    shutil.copy(data_dir / "cmu_asf_amc" / "20_11.amc", data / "20_11.amc")
    (tmp_path / "secret.txt").write_text("root:x:0:0:secret line of another file\n")
    os.symlink(tmp_path / "secret.txt", data / "20.asf")
    run = compose_run_config(
        f"data_dir={data}",
        "sequence.characters=[{name: A, file: 20_11.amc},{name: B, file: 20_11.amc}]",
    )
    with pytest.raises(AsfAmcError) as e:
        load_scene(run.sequence, run.skeleton, run.data_dir)
    assert "20.asf:1:" in str(e.value) and "not shown" in str(e.value)
    assert "secret" not in str(e.value)


@pytest.mark.parametrize(
    "text, message",
    [
        ("HIERARCHY\nROOT " + "N" * 5000 + "\n{\n", r":2: joint name longer than 100"),
        ("HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 " + "9" * 5000 + "\n", r":4: OFFSET of .*\.\.\.$"),
    ],
)
def test_names_and_values_in_messages_are_bounded(text, message):
    from mcmr.core.errors import BvhError
    from mcmr.io.bvh import parse_bvh

    with pytest.raises(BvhError, match=message) as e:
        parse_bvh(text, "t.bvh")
    assert len(str(e.value)) < 200


def test_a_hostile_asf_hierarchy_is_refused_while_it_is_read(tmp_path):
    """Hierarchy lines were kept and checked at the end of the file (33 MB: 20 s, 2.2 GB)."""
    from mcmr.core.errors import AsfAmcError
    from mcmr.io.asf import parse_asf

    text = ":version 1.10\n:name x\n:hierarchy\n  begin\n" + "q z\n" * 5000 + "  end\n"
    with pytest.raises(AsfAmcError, match=r":1005: the :hierarchy names more bones"):
        parse_asf(text, "t.asf")
    fields = ":bonedata\n  begin\n" + "".join(f"f{i} 1\n" for i in range(100)) + "  end\n"
    with pytest.raises(AsfAmcError, match=r":35: more than 32 fields in a bone block"):
        parse_asf(fields, "t.asf")


def test_a_busy_run_dir_gets_nothing_written(tmp_path):
    """A refused `mcmr run` into a folder another process holds leaves it as it was (Hydra
    wrote its .hydra/ files there before the job's lock was tried)."""

    job = tmp_path / "job"
    with held_by_another_process(job) as pid:
        r = mcmr("run", "method=db_ws", f"hydra.run.dir={job}")
    assert r.returncode == 1 and f"{job}: in use by job, pid {pid}" in r.stderr
    assert "Traceback" not in r.stderr
    assert sorted(p.name for p in job.iterdir()) == [".mcmr.lock"]
