"""``mcmr view``: the offline 3D page, checked in a real (headless) Chromium.

The browser tests (marker ``browser``) need Chromium (``/usr/bin/chromium``, Debian package
``chromium``; .ci/run installs it) and the ``playwright`` package (test extra): they skip,
saying which is missing, only where the browser is not installed.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from mcmr.core.errors import DataError
from mcmr.experiments.compose import compose_run_config
from mcmr.experiments.pipeline import run_to_dir
from mcmr.present.view import view_data, write_view

METHODS = ("srp_wos", "srp_ws", "db_wos", "db_ws", "mcmr")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROME_ARGS = [
    "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--no-first-run",
]  # fmt: skip


@pytest.fixture(scope="module")
def runs(data_dir, tmp_path_factory):
    """The five methods on high_five, A at 2.0x (116 frames)."""
    root = tmp_path_factory.mktemp("view_runs")
    out = {}
    for m in METHODS:
        run = compose_run_config(f"data_dir={data_dir}", f"method={m}", "target.scales=[2.0,1.0]")
        run_to_dir(run, root / m)
        out[m] = root / m
    return out


@pytest.fixture(scope="module")
def page_file(runs, tmp_path_factory):
    return write_view([runs[m] for m in METHODS], tmp_path_factory.mktemp("view") / "view.html")


def test_page_is_self_contained_and_small(page_file, runs):
    text = page_file.read_text()
    size = page_file.stat().st_size
    assert size < 3 * 2**20, size  # issue 15: a 116-frame, two-person, five-method page < 3 MB
    for bad in ("http://", "https://", 'src="', "<link"):  # nothing fetched from anywhere
        assert bad not in text.replace("http://www.w3.org", ""), bad
    data = json.loads(text.split('type="application/json">', 1)[1].split("</script>", 1)[0])
    assert [p["method"] for p in data["panels"]] == ["source", *METHODS]
    z = np.load(runs["mcmr"] / "retargeted.npz")
    import base64

    got = np.frombuffer(base64.b64decode(data["arrays"][-1]), "<f4").reshape(z["positions"].shape)
    np.testing.assert_allclose(got, z["positions"], atol=1e-6)  # float32 of the real result
    assert data["contact_names"] == ["RightHand", "RightHand"]
    assert data["colours"][0] == "#2ca02c"  # A green, as in Figure 4


def test_bad_runs_are_named(runs, data_dir, tmp_path):
    other = tmp_path / "threat"
    run_to_dir(
        compose_run_config(f"data_dir={data_dir}", "sequence=threat", "sequence.stop=40"), other
    )
    with pytest.raises(DataError, match=rf"{other}: not the same sequence .*threat against high"):
        view_data([runs["db_ws"], other])
    with pytest.raises(DataError, match=r"nope: no such job directory"):
        view_data([runs["db_ws"], tmp_path / "nope"])
    failed = tmp_path / "failed"
    failed.mkdir()
    (failed / "status.json").write_text(
        json.dumps({"status": "failed", "error_type": "ConvergenceError", "error": "no luck"})
    )
    with pytest.raises(DataError, match=r"failed: the job failed \(ConvergenceError: no luck\)"):
        view_data([failed])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DataError, match=r"empty: not a finished job directory"):
        view_data([runs["db_ws"], empty])
    assert not (tmp_path / "page.html").exists()


def test_cli_writes_the_page(runs, tmp_path):
    from helpers import mcmr

    out = tmp_path / "v.html"
    r = mcmr("view", str(runs["db_ws"]), str(runs["mcmr"]), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == str(out) and out.stat().st_size > 500_000
    r = mcmr("view", str(runs["db_ws"]), str(tmp_path / "missing"))
    assert r.returncode == 1 and "missing: no such job directory" in r.stderr


# ---------------------------------------------------------------- in the browser
@pytest.fixture(scope="module")
def browser():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("playwright is not installed (pip install -e '.[test]')")
    if CHROMIUM is None:
        pytest.skip("no Chromium on PATH (Debian: apt-get install chromium; .ci/run installs it)")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROME_ARGS)
        yield b
        b.close()


def _open(browser, page_file: Path, hash_: str = "", offline: bool = True):
    ctx = browser.new_context(viewport={"width": 1400, "height": 900}, offline=offline)
    requests: list[str] = []
    page = ctx.new_page()
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: requests.append(r.url))
    page.goto(page_file.as_uri() + (f"#{hash_}" if hash_ else ""))
    page.wait_for_function("document.body.dataset.ready === '1'", timeout=20_000)
    return ctx, page, errors, requests


@pytest.mark.browser
def test_page_opens_offline_without_errors_and_fast(browser, page_file):
    ctx, page, errors, requests = _open(browser, page_file)
    try:
        assert errors == []
        # Only the page itself and its own data: URLs (the embedded three.js modules).
        assert all(u.startswith(("file://", "data:")) for u in requests), requests
        ready = page.evaluate("window.mcmrView.readyAt")
        assert page.evaluate("window.mcmrView.panels") == 6
        assert ready < 1000, ready  # issue 15: opens in under a second (ms since navigation)
        assert page.locator("canvas").first.bounding_box()["width"] > 1000
    finally:
        ctx.close()


def _canvas_png(page) -> np.ndarray:
    import io

    import matplotlib.image as mpimg

    png = page.locator("#stage canvas").screenshot()
    return mpimg.imread(io.BytesIO(png), format="png")[..., :3]


@pytest.mark.browser
def test_slider_changes_the_drawn_frame(browser, page_file):
    ctx, page, errors, _ = _open(browser, page_file)
    try:
        before = _canvas_png(page)
        fc = page.evaluate("window.mcmrView.contactFrame")
        page.locator("#slider").fill(str(fc))
        assert page.evaluate("document.body.dataset.frame") == str(fc)
        assert page.locator("#frame").inner_text() == str(fc)
        after = _canvas_png(page)
        changed = np.abs(after - before).max(axis=-1) > 0.1
        assert changed.mean() > 0.002, changed.mean()  # the skeletons moved
        page.locator("#slider").fill("0")
        np.testing.assert_allclose(_canvas_png(page), before, atol=0.02)  # and back
        assert errors == []
    finally:
        ctx.close()


def _extent(img: np.ndarray, colour: str) -> float:
    """Vertical pixel extent of the pixels drawn in ``colour`` (unlit bones: exact colour,
    antialiased edges tolerated)."""
    rgb = np.array([int(colour[i : i + 2], 16) / 255 for i in (1, 3, 5)])
    mask = np.abs(img - rgb).max(axis=-1) < 0.12
    rows = np.flatnonzero(mask.any(axis=1))
    assert len(rows) > 10, f"no pixels of {colour}"
    return float(rows[-1] - rows[0])


@pytest.mark.browser
def test_contact_frame_shows_the_giant_twice_as_tall(browser, page_file, runs):
    """Side view of the mcmr panel alone at the contact frame: A's drawn height over B's is
    the height ratio in the positions (about 2), as the animation test checks in its GIF."""
    data = view_data([runs[m] for m in METHODS])
    fc = data["contact_frame"]
    mcmr_panel = 1 + METHODS.index("mcmr")
    z = np.load(runs["mcmr"] / "retargeted.npz")
    pos, ch = z["positions"][fc], z["character"]
    names = [str(x) for x in z["joint_names"]]
    head = [j for j, nm in enumerate(names) if nm == "Head"]
    assert 1.8 < pos[head[0], 1] / pos[head[1], 1] < 2.2  # the giant really is twice as tall
    # Drawn extents include the raised arms (the high five), so they compare at 1.5 here.
    want = np.ptp(pos[ch == 0, 1]) / np.ptp(pos[ch == 1, 1])
    assert 1.3 < want < 2.3
    hash_ = f"frame={fc}&side=1&panels={mcmr_panel}&body=0"
    ctx, page, errors, _ = _open(browser, page_file, hash_)
    try:
        img = _canvas_png(page)
        ratio = _extent(img, data["colours"][0]) / _extent(img, data["colours"][1])
        assert ratio == pytest.approx(want, rel=0.08), (ratio, want)
        assert errors == []
    finally:
        ctx.close()
    # The source alone: both about the same height (A unscaled there).
    ctx, page, errors, _ = _open(browser, page_file, f"frame={fc}&side=1&panels=0&body=0")
    try:
        img = _canvas_png(page)
        src = z["source"][fc]
        want0 = np.ptp(src[ch == 0, 1]) / np.ptp(src[ch == 1, 1])
        ratio0 = _extent(img, data["colours"][0]) / _extent(img, data["colours"][1])
        assert ratio0 == pytest.approx(want0, rel=0.08) and ratio0 < 1.3
        assert errors == []
    finally:
        ctx.close()


def _hostile_copy(runs, tmp_path) -> Path:
    """A copy of the DB-WS job whose label would break a page that pasted it into HTML or a
    script, with a NaN metric (JSON has none)."""
    d = tmp_path / "odd"
    shutil.copytree(runs["db_ws"], d)
    m = json.loads((d / "metrics.json").read_text())
    m["method_label"] = "</script><!--<script> a<b&c"
    m["contact_kept"] = float("nan")
    (d / "metrics.json").write_text(json.dumps(m))
    return d


def _one_character(runs, tmp_path) -> Path:
    """A job directory with character A only (as `mcmr sequence add NAME FILE` allows)."""
    d = tmp_path / "solo"
    d.mkdir()
    z = dict(np.load(runs["db_ws"] / "retargeted.npz"))
    keep = z["character"] == 0
    assert (z["parents"][keep] < keep.sum()).all()  # A's joints come first, parents inside
    z.update(
        positions=z["positions"][:, keep], source=z["source"][:, keep],
        joint_names=z["joint_names"][keep], parents=z["parents"][keep],
        character=z["character"][keep], character_names=z["character_names"][:1],
    )  # fmt: skip
    np.savez(d / "retargeted.npz", **z)
    (d / "metrics.json").write_text(json.dumps({"sequence": "solo", "method": "db_ws"}))
    return d


def test_hostile_labels_and_nan_stay_data(runs, tmp_path):
    page = write_view([_hostile_copy(runs, tmp_path)], tmp_path / "p.html").read_text()
    blob = page.split('type="application/json">', 1)[1].split("</script>", 1)[0]
    assert "<" not in blob and ">" not in blob  # nothing the HTML parser could act on
    data = json.loads(blob)
    assert data["panels"][1]["label"] == "</script><!--<script> a<b&c"
    assert "contact_kept" not in data["panels"][1]["summary"]  # NaN: no value, not "NaN"
    solo = view_data([_one_character(runs, tmp_path)])
    assert solo["contact_pair"] is None and solo["contact_frame"] == 0
    assert solo["character_names"] == ["A"] and solo["n_joints"] == 20


@pytest.mark.browser
def test_odd_pages_open_without_errors(browser, runs, tmp_path):
    for name, d in (
        ("odd", _hostile_copy(runs, tmp_path)),
        ("solo", _one_character(runs, tmp_path)),
    ):
        f = write_view([d], tmp_path / f"{name}.html")
        ctx, page, errors, _ = _open(browser, f)
        try:
            assert errors == [], (name, errors)
            if name == "odd":  # the label is shown as text
                assert "</script><!--<script> a<b&c" in page.locator("#numbers").inner_text()
            else:
                assert not page.locator("#tocontact").is_visible()
                page.locator("#slider").fill("30")
                assert page.evaluate("document.body.dataset.frame") == "30"
        finally:
            ctx.close()


@pytest.mark.browser
def test_overlay_colours_runs_by_method(browser, page_file):
    """Side by side, bones have the characters' colours; overlaid, each run its method's
    (sticks: unlit, exact colours)."""
    mcmr_panel = 1 + METHODS.index("mcmr")

    def share(img, colour):
        rgb = np.array([int(colour[i : i + 2], 16) / 255 for i in (1, 3, 5)])
        return (np.abs(img - rgb).max(axis=-1) < 0.08).mean()

    shares = {}
    for mode in ("", "&overlay=1"):
        ctx, page, errors, _ = _open(
            browser, page_file, f"frame=60&panels={mcmr_panel}&body=0{mode}"
        )
        try:
            img = _canvas_png(page)
            shares[mode] = (share(img, "#2ca02c"), share(img, "#17becf"))
            assert errors == []
        finally:
            ctx.close()
    (green_side, cyan_side), (green_over, cyan_over) = shares[""], shares["&overlay=1"]
    assert green_side > 1e-4 and cyan_side < 1e-5, shares
    assert cyan_over > 1e-4 and green_over < 1e-5, shares


# ---------------------------------------------------------------- bodies
def _drawn(img: np.ndarray) -> float:
    """Share of the canvas not background (#f4f4f2) nor grid grey."""
    bg = np.array([0xF4, 0xF4, 0xF2]) / 255
    off = np.abs(img - bg).max(axis=-1) > 0.08
    grey = np.ptp(img, axis=-1) < 0.06  # the floor grid's lines
    return float((off & ~grey).mean())


def _magenta(img: np.ndarray) -> float:
    """Share of the canvas in the interpenetration colour (lit magenta: red and blue well
    above green)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return float(((r > 0.45) & (b > 0.45) & (g < 0.25)).mean())


def _shifted_into_a(run_dir: Path, tmp_path: Path) -> Path:
    """A copy of the job with B moved 80% of the way to A's root (horizontally) on every
    frame: their bodies overlap, where the source's do not."""
    d = tmp_path / "into"
    shutil.copytree(run_dir, d)
    z = dict(np.load(d / "retargeted.npz"))
    P, ch = z["positions"], z["character"]
    roots = [np.flatnonzero((ch == c) & (z["parents"] < 0))[0] for c in (0, 1)]
    shift = (P[:, roots[0]] - P[:, roots[1]]) * np.array([1.0, 0.0, 1.0]) * 0.8
    P[:, ch == 1] += shift[:, None]
    np.savez(d / "retargeted.npz", **z)
    return d


def _penetrating_bones(data: dict, panel: int, f: int) -> list[str]:
    """The page's rule, computed here from the page's own data with the metric's segment
    distance: bones of different characters whose capsules overlap by more than
    penetration_depth beyond their closeness in the source."""
    import base64

    from mcmr.metrics.quality import segment_distances

    n, J = data["n_frames"], data["n_joints"]
    arr = [np.frombuffer(base64.b64decode(a), "<f4").reshape(n, J, 3) for a in data["arrays"]]
    ch, par = np.asarray(data["character"]), np.asarray(data["parents"])
    bones = [(j, p) for j, p in enumerate(par) if p >= 0]
    r = np.asarray(data["capsule_radius"]) * np.asarray(data["panels"][panel]["body_scale"])[ch]
    out = set()
    for ja, pa in bones:
        for jb, pb in bones:
            if ch[ja] >= ch[jb]:
                continue
            d = float(segment_distances(*(arr[panel][f, k] for k in (ja, pa, jb, pb))))
            d_src = float(segment_distances(*(arr[0][f, k] for k in (ja, pa, jb, pb))))
            allowed = min(r[ja] + r[jb], d_src)
            if allowed - d > data["penetration_depth"]:
                out |= {f"{data['character_names'][ch[ja]]}:{data['joint_names'][ja]}",
                        f"{data['character_names'][ch[jb]]}:{data['joint_names'][jb]}"}  # fmt: skip
    return sorted(out)


@pytest.mark.browser
def test_bodies_are_drawn_and_toggle_back_to_sticks(browser, page_file):
    """By default the page draws capsule bodies: the figures cover several times the pixels
    of the sticks; unticking 'bodies' gives the sticks again, as ``#body=0`` does."""
    mcmr_panel = 1 + METHODS.index("mcmr")
    ctx, page, errors, _ = _open(browser, page_file, f"frame=60&panels={mcmr_panel}")
    try:
        assert page.evaluate("window.mcmrView.bodies") is True
        body = _canvas_png(page)
        page.locator("#bodies").uncheck()
        assert page.evaluate("window.mcmrView.bodies") is False
        sticks = _canvas_png(page)
        assert errors == []
    finally:
        ctx.close()
    # measured 0.43% of the canvas against 0.11%
    assert _drawn(body) > 2.5 * _drawn(sticks) and _drawn(sticks) > 5e-4, (
        _drawn(body), _drawn(sticks))  # fmt: skip
    ctx, page, errors, _ = _open(browser, page_file, f"frame=60&panels={mcmr_panel}&body=0")
    try:
        np.testing.assert_allclose(_canvas_png(page), sticks, atol=0.02)
    finally:
        ctx.close()


@pytest.mark.browser
def test_interpenetration_is_coloured(browser, runs, tmp_path):
    """B pushed into the giant: the overlapping capsules turn magenta; the page's list of
    interpenetrating bones is the one the rule gives computed here, and on every frame checked
    the page colours something exactly where the penetration metric (run on that frame) finds
    an overlap deeper than metrics.penetration_depth. The mcmr run itself (no
    interpenetration at that frame) has none and no magenta."""
    from omegaconf import OmegaConf

    from mcmr.metrics.quality import MetricsSpec, Skeletons, penetration_metrics, size_factors

    f = 60
    ok_page = write_view([runs["mcmr"]], tmp_path / "ok.html")
    bad_dir = _shifted_into_a(runs["mcmr"], tmp_path)
    bad_page = write_view([bad_dir], tmp_path / "bad.html")
    want = _penetrating_bones(view_data([bad_dir]), 1, f)
    assert len(want) >= 4 and {w[0] for w in want} == {"A", "B"}
    assert _penetrating_bones(view_data([runs["mcmr"]]), 1, f) == []
    shots, per_frame = {}, {}
    frames = (0, 20, 40, 60, 80, 100, 115)
    for name, pf in (("ok", ok_page), ("bad", bad_page)):
        ctx, page, errors, _ = _open(browser, pf, f"frame={f}&panels=1")
        try:
            shots[name] = (_canvas_png(page), page.evaluate("window.mcmrView.penetrating(1)"))
            per_frame[name] = []
            for k in frames:
                page.evaluate(f"window.mcmrView.setFrame({k})")
                per_frame[name].append(bool(page.evaluate("window.mcmrView.penetrating(1)")))
            assert errors == []
        finally:
            ctx.close()
    assert shots["bad"][1] == want
    assert shots["ok"][1] == []
    assert _magenta(shots["bad"][0]) > 0.002 and _magenta(shots["ok"][0]) < 1e-4, (
        _magenta(shots["bad"][0]), _magenta(shots["ok"][0]))  # fmt: skip
    # The metric's verdict on each frame (its radii, size factors and touch allowance).
    cfg = OmegaConf.to_container(OmegaConf.load(runs["mcmr"] / "run_config.yaml"))
    radius = cfg["metrics"]["capsule_radius"] or cfg["skeleton"]["capsule_radius"]
    spec = MetricsSpec(bone_class=cfg["skeleton"]["bone_class"], radius=radius)
    for name, d in (("ok", runs["mcmr"]), ("bad", bad_dir)):
        z = np.load(d / "retargeted.npz")
        sk = Skeletons([str(v) for v in z["joint_names"]], z["parents"], z["character"])
        b = sk.bones
        lengths = np.linalg.norm(z["positions"][:, b[:, 0]] - z["positions"][:, b[:, 1]], axis=-1)
        scale = size_factors(z["source"], sk, lengths.mean(axis=0))
        metric = [penetration_metrics(z["positions"][k : k + 1], sk, spec, scale,
                                      z["source"][k : k + 1])[0] > spec.penetration_depth
                  for k in frames]  # fmt: skip
        assert per_frame[name] == metric, (name, per_frame[name], metric)
    assert sum(per_frame["bad"]) >= 5 and not any(per_frame["ok"])  # measured 6 of 7


def test_no_radius_for_some_bone_colours_nothing(runs, tmp_path):
    """Without a capsule radius for every bone the metric measures no penetration, so the
    page colours none (the bodies are drawn at the default radius)."""
    import yaml

    d = _shifted_into_a(runs["mcmr"], tmp_path)
    cfg = yaml.safe_load((d / "run_config.yaml").read_text())
    cfg["skeleton"]["bone_class"].pop("LeftForeArm")
    (d / "run_config.yaml").write_text(yaml.safe_dump(cfg))
    data = view_data([d])
    assert data["penetration_depth"] is None
    assert 0.05 in data["capsule_radius"]  # LeftForeArm's body: the default radius
    assert view_data([runs["mcmr"]])["penetration_depth"] == pytest.approx(0.01)
