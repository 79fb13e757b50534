"""``mcmr export RUN_DIR``: a finished job's result as BVH files (one per character), CSV of
joint positions, and one GLB with a skinned capsule body per character."""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from mcmr.core.errors import DataError
from mcmr.experiments.config import RunConfig, parse_run_config
from mcmr.experiments.pipeline import character_selection, load_options, read_character
from mcmr.io.atomic import atomic_write_all
from mcmr.io.export import write_bvh, write_positions_csv
from mcmr.io.gltf import BodyCharacter, write_glb
from mcmr.io.motion_file import SourceFrames, source_frames
from mcmr.model.repeat import ping_pong_indices
from mcmr.present.plots import character_colour
from mcmr.runs.jobdir import OUTPUT_NPZ, RUN_CONFIG, read_outputs

log = logging.getLogger("mcmr")

FORMATS = ("bvh", "csv", "glb")
GLB_NAME = "retargeted.glb"
DEFAULT_RADIUS = 0.05  # metres: the body's capsule where a bone has no capsule class


def load_run(run_dir: str | Path, data_dir: str | None = None) -> tuple[RunConfig, dict]:
    """The job's config (``run_config.yaml``) and outputs (``retargeted.npz``)."""
    d = Path(run_dir)
    for f in (RUN_CONFIG, OUTPUT_NPZ):
        if not (d / f).is_file():
            raise DataError(f"{d} is not a finished job directory: {f} is missing")
    run = parse_run_config(OmegaConf.load(d / RUN_CONFIG))
    if data_dir is not None:
        run.data_dir = data_dir
    return run, read_outputs(d)


def character_sources(run: RunConfig, z: dict) -> list[SourceFrames]:
    """Every character's source rotations, on the job's frames (checked against its source)."""
    opts = load_options(run.sequence, run.limits)
    out = []
    for c, ch in enumerate(run.sequence.characters):
        own, data = read_character(ch, opts, run.data_dir)
        src = source_frames(data, own, character_selection(data, own, run.skeleton))
        if not data.has_rotations:
            log.warning(
                "%s: %s holds joint positions only: each exported bone's rotation is the "
                "minimal rotation from its rest direction (no twist about the bone)",
                ch.name, data.path,
            )  # fmt: skip
        if ch.offset is not None:  # placed beside the others, as the job loaded it
            from mcmr.core.motion import Motion

            m = src.motion
            moved = Motion(m.skeleton, m.positions + np.asarray(ch.offset), m.fps)
            src = dataclasses.replace(src, motion=moved)
        if run.sequence.loop_to is not None:
            idx = ping_pong_indices(src.joint_frames.shape[0], run.sequence.loop_to)
            from mcmr.core.motion import Motion

            m = src.motion
            src = SourceFrames(
                Motion(m.skeleton, m.positions[idx], m.fps),
                src.joint_frames[idx],
                src.bone_frames[idx],
                src.offset_parent,
                src.is_end_site,
                src.leaf_offsets,
            )
        mine = z["source"][:, z["character"] == c]
        if mine.shape != src.motion.positions.shape or not np.allclose(
            mine, src.motion.positions, atol=1e-9
        ):
            raise DataError(
                f"{data.path}: this file no longer gives the job's source motion (changed data or "
                f"config since the job ran); cannot export"
            )
        out.append(src)
    return out


def joint_radii(bone_class: Mapping[str, str], capsule_radius: Mapping[str, float],
                names, parents) -> np.ndarray:  # fmt: skip
    """(m,) capsule radius of each joint's bone to its parent (metres, at the source's size):
    ``capsule_radius`` of the joint's ``bone_class`` (the skeleton config's: the radii the
    method uses); :data:`DEFAULT_RADIUS` for a bone with none (logged; a root has no bone)."""
    out, missing = [], []
    for nm, p in zip(names, parents, strict=True):
        r = capsule_radius.get(bone_class.get(str(nm), ""))
        if r is None:
            if p >= 0:
                missing.append(str(nm))
            r = DEFAULT_RADIUS
        out.append(float(r))
    if missing:
        log.info("no capsule class for %s; their bodies have radius %.2f m",
                 missing, DEFAULT_RADIUS)  # fmt: skip
    return np.asarray(out)


def export_run(
    run_dir: str | Path,
    out_dir: str | Path | None = None,
    unit: float = 0.01,
    data_dir: str | None = None,
    formats: tuple[str, ...] | list[str] = FORMATS,
) -> list[Path]:
    """Write ``formats`` of a finished job into ``out_dir`` (default ``RUN_DIR/export``):
    ``bvh``: ``<character>.bvh`` per character (lengths in ``unit`` metres); ``csv``:
    ``positions.csv`` (metres); ``glb``: ``retargeted.glb``, every character with its skinned
    body (:func:`mcmr.io.gltf.write_glb`). All files or none: each is written to a temporary
    first, and they are renamed into place only once every one has been written. Returns the
    files written."""
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise DataError(f"export: unknown format(s) {bad or formats}; choose from {list(FORMATS)}")
    run, z = load_run(run_dir, data_dir)
    out = Path(out_dir) if out_dir else Path(run_dir) / "export"
    # The source rotations (read from the source files) only where a format needs them.
    srcs = character_sources(run, z) if {"bvh", "glb"} & set(formats) else []
    fps = float(z["fps"])
    items: list[tuple[Path, Callable[[str], object]]] = []
    for c, (ch, src) in enumerate(zip(run.sequence.characters, srcs, strict=True)):
        if "bvh" not in formats:
            break
        pos = z["positions"][:, z["character"] == c]
        target = (out / f"{ch.name}.bvh").resolve()
        if target.parent != out.resolve():  # the name is checked at the config gate too
            raise DataError(f"{run_dir}: character name {ch.name!r} would write outside {out}")
        items.append((target, lambda tmp, pos=pos, src=src: write_bvh(tmp, pos, src, fps, unit)))
    if "csv" in formats:
        items.append((out / "positions.csv", lambda tmp: write_positions_csv(
            tmp, z["positions"], z["joint_names"], z["character"], z["character_names"], fps,
            z["parents"])))  # fmt: skip
    if "glb" in formats:
        bodies = []
        for c, (ch, src) in enumerate(zip(run.sequence.characters, srcs, strict=True)):
            mine = z["character"] == c
            bodies.append(
                BodyCharacter(
                    name=ch.name,
                    positions=z["positions"][:, mine],
                    src=src,
                    radius=joint_radii(
                        run.skeleton.bone_class,
                        run.skeleton.capsule_radius,
                        z["joint_names"][mine],
                        src.motion.skeleton.parents,
                    ),  # fmt: skip
                    colour=character_colour(c),
                )
            )
        items.append((out / GLB_NAME, lambda tmp: write_glb(tmp, bodies, fps)))
    atomic_write_all(items)
    return [Path(p) for p, _ in items]
