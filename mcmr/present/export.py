"""``mcmr export RUN_DIR``: a finished job's result as BVH files (one per character) and CSV."""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from mcmr.core.errors import DataError
from mcmr.experiments.config import RunConfig, parse_run_config
from mcmr.experiments.pipeline import character_selection, load_options, read_character
from mcmr.io.export import write_bvh, write_positions_csv
from mcmr.io.motion_file import SourceFrames, source_frames
from mcmr.model.repeat import ping_pong_indices
from mcmr.runs.jobdir import OUTPUT_NPZ, RUN_CONFIG, read_outputs

log = logging.getLogger("mcmr")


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


def export_run(
    run_dir: str | Path,
    out_dir: str | Path | None = None,
    unit: float = 0.01,
    data_dir: str | None = None,
) -> list[Path]:
    """Write ``<character>.bvh`` per character and ``positions.csv`` into ``out_dir``
    (default ``RUN_DIR/export``)."""
    run, z = load_run(run_dir, data_dir)
    out = Path(out_dir) if out_dir else Path(run_dir) / "export"
    srcs = character_sources(run, z)
    fps = float(z["fps"])
    files = []
    for c, (ch, src) in enumerate(zip(run.sequence.characters, srcs, strict=True)):
        pos = z["positions"][:, z["character"] == c]
        target = (out / f"{ch.name}.bvh").resolve()
        if target.parent != out.resolve():  # the name is checked at the config gate too
            raise DataError(f"{run_dir}: character name {ch.name!r} would write outside {out}")
        files.append(write_bvh(target, pos, src, fps, unit))
    files.append(
        write_positions_csv(
            out / "positions.csv",
            z["positions"],
            z["joint_names"],
            z["character"],
            z["character_names"],
            fps,
        )
    )
    return files
