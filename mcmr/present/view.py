"""``mcmr view RUN_DIR... [--out FILE.html]``: one self-contained, offline 3D page of runs.

The source and each run of one sequence, side by side or overlaid, drawn by three.js (vendored
from npm, ``mcmr/viewer_assets``; embedded as ``data:`` modules, so the page opens from
``file://`` with no network): orbit/zoom camera, frame slider, play/pause and speed, the floor
grid, the sequence's contact pair with its distance (red within the contact threshold), and a
per-frame plot of the contact gap and each character's lowest foot height linked to the
slider. Positions are stored as float32, base64. Colours and names as in Figure 4 (the scaled
character A green).

Three.js rather than plotly: plotly's offline bundle alone (``plotly.min.js`` of plotly 7.2.0
from PyPI) is 4.8 MB, over the 3 MB a two-person, five-method page may take; three.js's module
is 0.69 MB (0.92 MB as base64) and draws skeletons as solid bones with an orbit camera.
"""

from __future__ import annotations

import base64
import html
import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from mcmr.core.errors import DataError
from mcmr.io.atomic import atomic_write_text
from mcmr.metrics.quality import MetricsSpec, Skeletons, size_factors
from mcmr.present.export import joint_radii
from mcmr.present.plots import (
    METHOD_STYLE,
    character_colour,
    contact_frame,
)
from mcmr.runs.jobdir import RUN_CONFIG, read_outputs

ASSETS = Path(__file__).resolve().parent / "viewer_assets"
VIEW_TEMPLATE = ASSETS / "view.html"


def _load_run(run_dir: Path) -> dict[str, Any]:
    """:func:`mcmr.runs.jobdir.read_outputs` and the job's config (errors name the directory)."""
    d = read_outputs(run_dir)
    d["config"] = _run_config(run_dir)
    return d


def _run_config(run_dir: Path) -> dict[str, Any]:
    try:
        from omegaconf import OmegaConf

        return OmegaConf.to_container(OmegaConf.load(run_dir / RUN_CONFIG))  # type: ignore[return-value]
    except Exception:  # noqa: BLE001 - a job written by hand may lack it: defaults then
        return {}


def _script_json(obj: Any) -> str:
    """JSON that cannot end or re-open the <script> it sits in: <, > and & escaped as
    \\u003c, \\u003e, \\u0026 (valid JSON, read back unchanged)."""
    text = json.dumps(obj, allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _finite(obj: Any) -> Any:
    """``obj`` with non-finite floats as None (JSON has no NaN)."""
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


def _b64(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype="<f4").tobytes()).decode("ascii")


def _module_url(name: str) -> str:
    src = (ASSETS / name).read_bytes()
    return "data:text/javascript;base64," + base64.b64encode(src).decode("ascii")


def _joint_indices(names, character, wanted, c: int) -> list[int]:
    return [j for j, nm in enumerate(names) if character[j] == c and nm in wanted]


def body_scales(pos: np.ndarray, src: np.ndarray, sk: Skeletons) -> list[float]:
    """Each character's size in ``pos`` against the source ``src`` (both (n, J, 3)), as the
    penetration metric scales the capsules (:func:`mcmr.metrics.quality.size_factors`: its
    summed mean bone lengths over the source's)."""
    b = sk.bones
    lengths = np.linalg.norm(pos[:, b[:, 0]] - pos[:, b[:, 1]], axis=-1).mean(axis=0)
    return [float(v) for v in size_factors(src, sk, lengths)]


def body_radii(cfg: dict[str, Any], names: list[str], parents: np.ndarray
               ) -> tuple[list[float], bool]:  # fmt: skip
    """The capsule radius of each joint's bone to its parent at the source's size (metres)
    that the penetration metric uses (``metrics.capsule_radius`` where set, else the skeleton
    config's), and whether every bone has one (else nothing is coloured as interpenetrating:
    the metric has no radius either)."""
    skel = cfg.get("skeleton", {}) or {}
    radius = (cfg.get("metrics", {}) or {}).get("capsule_radius") or skel.get("capsule_radius")
    bone_class = skel.get("bone_class") or {}
    bones = [nm for nm, p in zip(names, parents, strict=True) if p >= 0]
    complete = all(bone_class.get(nm) in (radius or {}) for nm in bones)
    return [float(r) for r in joint_radii(bone_class, radius or {}, names, parents)], complete


def view_data(run_dirs: list[str | Path]) -> dict[str, Any]:
    """Everything the page draws, from the job directories (all of one sequence)."""
    if not run_dirs:
        raise DataError("view: give at least one job directory")
    dirs = [Path(d) for d in run_dirs]
    runs = [_load_run(d) for d in dirs]
    first, src = runs[0], runs[0]["source"]
    seq0 = first["metrics"].get("sequence")
    for d, r in zip(dirs, runs, strict=True):
        seq = r["metrics"].get("sequence")
        if (
            (seq0 and seq and seq != seq0)
            or r["source"].shape != src.shape
            or not np.allclose(r["source"], src)
        ):
            raise DataError(
                f"{d}: not the same sequence as {dirs[0]} ({seq or '?'} against {seq0 or '?'}, "
                f"sources differ): one page shows runs of one sequence"
            )
    names = [str(n) for n in first["joint_names"]]
    character = first["character"].astype(int)
    char_names = [str(n) for n in first["character_names"]]
    cfg = first["config"]
    seq_cfg = cfg.get("sequence", {}) or {}
    skel_cfg = cfg.get("skeleton", {}) or {}
    contact = seq_cfg.get("contact")
    pair = None
    if contact and len(contact) >= 2:
        idx = [_joint_indices(names, character, {contact[c]}, c) for c in (0, 1)]
        if all(idx):
            pair = [idx[0][0], idx[1][0]]
    threshold = (
        seq_cfg.get("contact_threshold")
        or (cfg.get("metrics", {}) or {}).get("contact_threshold")
        or first["metrics"].get("contact_threshold")
        or 0.2
    )
    feet = set(skel_cfg.get("feet") or [])
    foot_sets = []
    for c in range(len(char_names)):
        js = _joint_indices(names, character, feet, c) if feet else []
        foot_sets.append(js or [j for j in range(len(names)) if character[j] == c])
    parents = np.asarray(first["parents"], dtype=np.int64)
    radii, coloured = body_radii(cfg, names, parents)
    panels = [{"label": "source", "method": "source", "dir": "", "summary": {},
               "body_scale": [1.0] * len(char_names)}]  # fmt: skip
    sk = Skeletons(names, parents, character)
    arrays = [_b64(src)]
    for d, r in zip(dirs, runs, strict=True):
        m = r["metrics"]
        method = m.get("method", "")
        label = m.get("method_label") or METHOD_STYLE.get(method, (d.name,))[0]
        panels.append(
            {
                "label": label,
                "method": method,
                "dir": str(d),
                "scales": m.get("scales"),
                "body_scale": body_scales(r["positions"], src, sk),
                "summary": {
                    k: m[k]
                    for k in (
                        "bone_err_max",
                        "t_total_per_frame",
                        "contact_kept",
                        "interaction_err_mean",
                        "floor_penetration_max",
                        "penetration_max",
                        "spine_bend_deg_c0",
                    )  # fmt: skip
                    if isinstance(m.get(k), int | float) and np.isfinite(m[k])
                },
            }
        )
        arrays.append(_b64(r["positions"]))
    labels = [p["label"] for p in panels[1:]]
    scales = {str(p.get("scales")) for p in panels[1:]}
    title = f"{seq0 or 'sequence'}: " + ", ".join(labels)
    if len(scales) == 1 and None not in scales:
        title += f" (scales {scales.pop()})"
    return {
        "title": title,
        "sequence": seq0,
        "fps": float(first["fps"]),
        "n_frames": int(src.shape[0]),
        "n_joints": int(src.shape[1]),
        "joint_names": names,
        "parents": [int(p) for p in parents],
        "character": [int(c) for c in character],
        "character_names": char_names,
        "colours": [character_colour(c) for c in range(len(char_names))],
        "method_colours": {k: v[1] for k, v in METHOD_STYLE.items() if v[1]},
        "floor": float(skel_cfg.get("floor_height", 0.0) or 0.0),
        "contact_pair": pair,
        "contact_names": list(contact[:2]) if pair else None,
        "contact_threshold": float(threshold),
        "contact_frame": contact_frame(src, np.asarray(names), character, contact),
        "feet": foot_sets,
        # Bodies: the capsule radius of each joint's bone to its parent at the source's size
        # (the penetration metric's), and the overlap (m) beyond the source's own closeness
        # above which two characters' capsules are coloured as interpenetrating
        # (metrics.penetration_depth; None: some bone has no radius, nothing is coloured).
        "capsule_radius": radii,
        "penetration_depth": float(
            (cfg.get("metrics", {}) or {}).get("penetration_depth") or MetricsSpec.penetration_depth
        )
        if coloured
        else None,
        "panels": panels,
        "arrays": arrays,
    }


def write_view(run_dirs: list[str | Path], out: str | Path, footer: str = "") -> Path:
    """Write the page for ``run_dirs`` (one sequence) to ``out``; returns its path."""
    data = view_data(run_dirs)
    data["footer"] = footer
    imports = {
        "three": _module_url("three.module.min.js"),
        "three/addons/controls/OrbitControls.js": _module_url("OrbitControls.js"),
    }
    values = {
        "TITLE": html.escape(data["title"]),
        "IMPORTMAP": _script_json({"imports": imports}),
        "DATA": _script_json(_finite(data)),
    }
    # One pass: a value that happens to contain a marker is not substituted again.
    page = re.sub(r"__(TITLE|IMPORTMAP|DATA)__", lambda m: values[m.group(1)],
                  VIEW_TEMPLATE.read_text())  # fmt: skip
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, page)
    return out
