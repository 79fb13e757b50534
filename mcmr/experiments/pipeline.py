"""From a validated :class:`RunConfig` to files: load the scene, retarget, write the outputs.

Used by ``mcmr run``; usable directly from Python. Outputs are written atomically (temporary
name, then rename) and ``metrics.json`` last, so a directory with ``metrics.json`` is complete.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import OmegaConf

from mcmr.body.joints import JointSelection, infer_joint_selection, selection_fits
from mcmr.body.topology import infer_parts, merge_parts
from mcmr.core.conventions import to_canonical
from mcmr.core.errors import ConfigError, ValidationError
from mcmr.core.limits import Limits, fit_window, solve_bytes
from mcmr.core.motion import Motion
from mcmr.core.scene import Character, Scene, make_scene
from mcmr.core.threads import fixed_blas_threads
from mcmr.experiments.config import (
    CharacterFile,
    RunConfig,
    SequenceConfig,
    SkeletonConfig,
    VariantConfig,
)
from mcmr.io.atomic import atomic_write_text
from mcmr.io.data import inside_data_dir, locate
from mcmr.io.motion_file import (
    LoadOptions,
    MotionData,
    motion_from_bvh,
    read_motion_data,
    renamed,
    selection_tree,
)
from mcmr.metrics.quality import Skeletons, compute_metrics, contact_gap_metrics
from mcmr.metrics.quality import capsule_radii as bone_capsule_radii
from mcmr.model.repeat import loop_with_reverse
from mcmr.model.stiffness import stiffness_weights
from mcmr.model.targets import target_lengths
from mcmr.optimize import RetargetResult, SolverConfig, retarget
from mcmr.optimize.auto import fit_fallback
from mcmr.optimize.auto import memory_kind as auto_memory_kind
from mcmr.runs.jobdir import RUN_CONFIG, write_outputs

log = logging.getLogger("mcmr")


def load_options(seq: SequenceConfig, limits: Limits | None = None) -> LoadOptions:
    return LoadOptions(
        limits=limits or Limits(),
        unit=seq.unit,
        up_axis=seq.up_axis,
        handedness=seq.handedness,
        drop_first_frame=seq.drop_first_frame,
        start=seq.start,
        stop=seq.stop,
        fps=seq.fps,
    )


def joint_selection(skel: SkeletonConfig) -> JointSelection:
    return JointSelection(
        drop=tuple(skel.drop),
        end_sites=tuple(skel.end_sites),
        merge_coincident=skel.merge_coincident,
        source=f"skeleton config {skel.name!r}",
    )


def character_selection(
    data: MotionData, opts: LoadOptions, skel: SkeletonConfig
) -> JointSelection:
    """The joints to keep of one parsed file: ``skel``'s selection, or, with
    ``skel.infer_joints`` or where ``skel`` names joints the file lacks, the selection inferred
    from the file's tree (:func:`mcmr.body.joints.infer_joint_selection`; logged)."""
    sel = joint_selection(skel)
    tree = renamed(data, opts.rename)
    missing = selection_fits(sel, tree.names)
    if not skel.infer_joints and not missing:
        return sel
    if missing:
        log.warning(
            "%s: skeleton config %r does not fit this file (no joints %s): inferring its "
            "skeleton from the file's joint tree (skeleton=auto)",
            data.path, skel.name, missing[:4],
        )  # fmt: skip
    # the tree joint selection sees (attach applied, metres, mirrored if left-handed), turned
    # into mcmr's +Y-up frame (the head is found by its height)
    parents, offsets = selection_tree(tree, opts, JointSelection())
    if opts.up_axis != "y":
        offsets = offsets @ to_canonical(opts.up_axis).T
    inferred = infer_joint_selection(tree.names, parents, offsets, tree.is_end_site, data.path)
    log.info(
        "%s: inferred joints: dropped %s (tiny leaves), end sites kept %s, zero offsets merged",
        data.path, list(inferred.drop), list(inferred.end_sites),
    )  # fmt: skip
    return inferred


def read_character(
    c: CharacterFile, opts: LoadOptions, data_dir: str | os.PathLike | None
) -> tuple[LoadOptions, MotionData]:
    """The loading options of character ``c`` (``opts`` with its own settings) and its file's
    contents; the file is found in the data directory (:func:`mcmr.io.data.locate`), and read
    errors quote its lines only if it lies inside it."""
    path = locate(c.file, data_dir, key=f"sequence.characters[{c.name}].file")
    own = dataclasses.replace(c.load_options(opts), quote_lines=inside_data_dir(path, data_dir))
    return own, read_motion_data(path, own)


def load_scene(
    seq: SequenceConfig, skel: SkeletonConfig, data_dir: str | None, limits: Limits | None = None
) -> Scene:
    """Read every character file of ``seq`` (relative to the data directory, or absolute) into
    a scene, within ``limits`` (default :class:`Limits`)."""
    if seq.variant.active:
        seq = resolved_sequence(seq, skel, data_dir, limits)
    opts = load_options(seq, limits)
    chars = []
    for c in seq.characters:
        own, data = read_character(c, opts, data_dir)
        sel = character_selection(data, own, skel)
        motion = motion_from_bvh(data, own, sel)
        if c.offset is not None:  # placed side by side with the others
            motion = Motion(motion.skeleton, motion.positions + np.asarray(c.offset), motion.fps)
        chars.append(Character(c.name, motion, inferred=sel != joint_selection(skel)))
    try:
        scene = make_scene(chars)
    except ValidationError as e:
        files = ", ".join(c.file for c in seq.characters)
        raise ValidationError(f"sequence {seq.name!r} ({files}): {e}") from None
    return scene if seq.loop_to is None else loop_with_reverse(scene, seq.loop_to)


VARIANTS_VERSION = 1
"""Bumped when :mod:`mcmr.experiments.variants` writes other files: cached variants are then
rewritten."""


def variant_cache_dir() -> Path:
    """Where stress-variant files are written: ``$MCMR_CACHE_DIR``, else ``~/.cache/mcmr``."""
    return Path(os.environ.get("MCMR_CACHE_DIR") or Path.home() / ".cache" / "mcmr") / "variants"


def variant_sequence(seq: SequenceConfig, data_dir: str | None) -> SequenceConfig:
    """``seq`` with its files rewritten as ``seq.variant`` says (:mod:`mcmr.experiments.variants`;
    written
    once into :func:`variant_cache_dir`, named by a hash of the source file and the variant),
    and the loading options a user would declare for them (unit, up axis, no T-pose row)."""
    import hashlib

    from mcmr.experiments.variants import make_variant

    v = seq.variant
    if not (v.rig or v.z_up_metres or v.lying):
        return seq
    chars = []
    last = len(seq.characters) - 1
    head = lying_head(seq, data_dir) if v.lying else None
    for i, c in enumerate(seq.characters):
        path = locate(c.file, data_dir, key=f"sequence.characters[{c.name}].file")
        if path.suffix.lower() != ".bvh":
            raise ConfigError(f"sequence.variant: {path} is not a BVH file (variants need BVH)")
        rig = v.rig if i == 0 else None
        lying = head if i == last else None
        unit = c.unit or seq.unit
        drop = seq.drop_first_frame if c.drop_first_frame is None else c.drop_first_frame
        h = hashlib.sha256(path.read_bytes())
        h.update(f"|{VARIANTS_VERSION}|{rig}|{v.z_up_metres}|{unit}|{drop}".encode())
        if lying is not None:
            h.update(f"|lying {lying[0]:.6f} {lying[1]:.6f}".encode())
        name = h.hexdigest()[:16]
        out = variant_cache_dir() / f"{path.stem}_{rig or 'same'}_{name}.bvh"
        if not out.is_file():
            out.parent.mkdir(parents=True, exist_ok=True)
            make_variant(
                path, out, rig=rig, z_up_metres=v.z_up_metres, unit=unit, drop_t_pose=drop,
                lying=lying,
            )  # fmt: skip
        over: dict[str, Any] = {"file": str(out), "drop_first_frame": False}
        if v.z_up_metres:
            over.update(unit=1.0, up_axis="z")
        chars.append(dataclasses.replace(c, **over))
    contact = seq.contact
    if contact and v.rig:  # the first character's contact joint by its name in the new rig
        from mcmr.experiments.variants import LAB_LIKE_RENAME, SMPL_LIKE_RENAME

        names = SMPL_LIKE_RENAME if v.rig == "smpl_like" else LAB_LIKE_RENAME
        contact = [names.get(contact[0], contact[0]), *contact[1:]]
    rest = dataclasses.replace(v, rig=None, z_up_metres=False, lying=False)  # only approach left
    return dataclasses.replace(seq, characters=chars, contact=contact, variant=rest)


def lying_head(seq: SequenceConfig, data_dir: str | None) -> tuple[float, float]:
    """The horizontal direction (x, z) in which the last character of ``seq`` is laid down
    (``sequence.variant.lying``): away from the others, from their mean root position to its
    own (over each file's frames, metres); -z where they coincide."""
    from mcmr.experiments.variants import mean_root_path

    mean = []
    for c in seq.characters:
        path = locate(c.file, data_dir, key=f"sequence.characters[{c.name}].file")
        unit = c.unit or seq.unit
        mean.append(mean_root_path(path) * unit + np.asarray(c.offset or [0.0, 0.0, 0.0])[[0, 2]])
    d = mean[-1] - np.mean(mean[:-1], axis=0) if len(mean) > 1 else np.zeros(2)
    norm = float(np.linalg.norm(d))
    return (0.0, -1.0) if norm < 1e-6 else (float(d[0] / norm), float(d[1] / norm))


def resolved_sequence(
    seq: SequenceConfig, skel: SkeletonConfig, data_dir: str | None, limits: Limits | None = None
) -> SequenceConfig:
    """``seq`` with its stress variant written out: the rewritten files
    (:func:`variant_sequence`), and the approach as the last character's ``offset``
    (:func:`approach_shift`), so that the result loads (and exports) as a plain sequence."""
    seq = variant_sequence(seq, data_dir)
    v = seq.variant
    if not v.approach or len(seq.characters) < 2:
        return dataclasses.replace(seq, variant=VariantConfig())
    plain = dataclasses.replace(seq, variant=VariantConfig())
    shift = approach_shift(load_scene(plain, skel, data_dir, limits), v.approach_overlap)
    last = seq.characters[-1]
    offset = (np.asarray(last.offset or [0.0, 0.0, 0.0]) + shift).tolist()
    chars = [*seq.characters[:-1], dataclasses.replace(last, offset=offset)]
    return dataclasses.replace(plain, characters=chars)


APPROACH_RADIUS = 0.06
"""Radius (m) of a typical limb capsule, for the approach variant."""


def approach_shift(scene: Scene, overlap: float) -> np.ndarray:
    """(3,) horizontal translation of the last character toward the first (along their roots'
    line at the frame where the roots are closest) after which, at their closest frame, the
    axes of their closest bones (bones to an end joint, hands and toes, left out: those may
    touch in the source already) are ``overlap`` inside two typical limb capsules of each
    other: ``2 APPROACH_RADIUS - overlap`` apart (bisection)."""
    from mcmr.body.geometry import segment_closest
    from mcmr.core.conventions import GROUND_AXES

    ra, rb = scene.roots[0], scene.roots[-1]
    g = list(GROUND_AXES)
    gap = np.linalg.norm(scene.positions[:, ra, g] - scene.positions[:, rb, g], axis=1)
    f = int(np.argmin(gap))
    u = np.zeros(3)
    u[g] = scene.positions[f, ra, g] - scene.positions[f, rb, g]
    u /= max(np.linalg.norm(u), 1e-12)
    leaf = np.ones(scene.n_joints, bool)
    leaf[scene.parents[scene.parents >= 0]] = False
    body = scene.bones[~leaf[scene.bones[:, 0]]]
    owner = scene.character[body[:, 0]]
    ba, bb = body[owner == 0], body[owner == scene.n_characters - 1]
    P = scene.positions

    def closest(shift: float) -> float:
        q = P + 0.0
        q[:, scene.character == scene.n_characters - 1] += shift * u
        d = segment_closest(
            P[:, ba[:, 0]][:, :, None], P[:, ba[:, 1]][:, :, None],
            q[:, bb[:, 0]][:, None], q[:, bb[:, 1]][:, None],
        )[2]  # fmt: skip
        return float(d.min())

    target = 2 * APPROACH_RADIUS - overlap
    if closest(0.0) <= target:
        return np.zeros(3)
    lo, hi = 0.0, float(gap[f])
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if closest(mid) > target else (lo, mid)
    log.info("sequence variant: %r moved %.3f m toward %r", scene.characters[-1].name, hi,
             scene.characters[0].name)  # fmt: skip
    return hi * u


LIST_PARTS = ("spine", "feet", "end_effectors", "knees", "elbows")


def complete_skeleton(skel: SkeletonConfig, scene: Scene) -> SkeletonConfig:
    """``skel`` with every body-part entry it leaves empty (stiffness classes, spine, feet, end
    effectors, knees, elbows, capsule classes, contact feet) inferred from the scene's
    skeletons (:mod:`mcmr.body.topology`), and with the parts of every character whose file the
    config does not describe (another rig: its joints were inferred, ``Character.inferred``)
    inferred and added; entries the config names are kept as they are (a joint of a described
    file missing from them is an error later, naming it). Logs what it inferred."""
    if any(s is scene and done is skel for s, done in _COMPLETED):
        return skel  # completed for this scene already (run_to_dir, then solve and metrics)
    want = {
        "stiffness": not skel.stiffness,
        "spine": not skel.spine,
        "feet": not skel.feet,
        "end_effectors": not skel.end_effectors,
        "knees": not skel.knees,
        "elbows": not skel.elbows,
        "bone_class": not skel.bone_class,
        "contact": not skel.foot_contact.joints,
    }
    foreign = [ch for ch in scene.characters if ch.inferred]
    if not any(want.values()) and not foreign:
        return skel
    per = []
    for ch in scene.characters:
        sk = ch.motion.skeleton
        parts = infer_parts(sk.names, sk.parents, ch.motion.positions[0], f"character {ch.name!r}")
        if ch in foreign:
            log.info("character %r: inferred body parts: %s", ch.name, parts.describe())
        per.append((ch in foreign, parts))
    every = merge_parts([p for _, p in per])
    other = merge_parts([p for f, p in per if f])
    over: dict[str, Any] = {}
    for key in ("stiffness", "bone_class"):
        mine = dict(getattr(skel, key))
        add = getattr(every if want[key] else other, key)
        over[key] = {**mine, **{k: v for k, v in add.items() if k not in mine}}
    for key in LIST_PARTS:
        mine = list(getattr(skel, key))
        add = getattr(every if want[key] else other, key)
        over[key] = mine + [n for n in add if n not in mine]
    mine = list(skel.foot_contact.joints)
    add = (every if want["contact"] else other).contact_joints
    over["foot_contact"] = dataclasses.replace(
        skel.foot_contact, joints=mine + [n for n in add if n not in mine]
    )
    done = dataclasses.replace(skel, **over)
    _COMPLETED[:] = [*_COMPLETED[-1:], (scene, done)]
    return done


_COMPLETED: list[tuple[Scene, SkeletonConfig]] = []
"""The last two (scene, completed skeleton) pairs, by identity: a job completes its skeleton
once, not again in the solve and the metrics (the inference logs what it inferred once)."""


def resolve_variant(run: RunConfig) -> RunConfig:
    """``run`` with its sequence's stress variant written out (:func:`resolved_sequence`):
    the files, units, axes, offsets and contact joint names the job actually reads."""
    if not run.sequence.variant.active:
        return run
    seq = resolved_sequence(run.sequence, run.skeleton, run.data_dir, run.limits)
    return dataclasses.replace(run, sequence=seq)


def solve(run: RunConfig, scene: Scene) -> tuple[RetargetResult, np.ndarray]:
    """Retarget ``scene`` as ``run`` says. Returns the result and the target bone lengths."""
    run = resolve_variant(run)
    run = dataclasses.replace(run, skeleton=complete_skeleton(run.skeleton, scene))
    lengths = target_lengths(scene, run.target.scales, run.target.bone_lengths)
    method = run.method
    S = stiffness_weights(
        scene.joint_names,
        run.skeleton.stiffness,
        run.stiffness.weights,
        enabled=method.stiffness,
        source=f"skeleton config {run.skeleton.name!r} (stiffness)",
    )
    result = retarget(
        scene,
        lengths,
        method,
        S,
        run.solver,
        n_neighbors=run.mesh.n_neighbors,
        floor_height=run.skeleton.floor_height,
        foot_contact=run.skeleton.foot_contact,
        capsule_radius=capsule_radii(run, scene) if method.collisions else None,
        end_effectors=tuple(run.skeleton.end_effectors),
        contact_threshold=run.sequence.contact_threshold,
        contact=run.sequence.contact,
        knees=tuple(run.skeleton.knees),
    )
    return result, lengths


def memory_kind(run: RunConfig) -> str:
    """The solver a job's memory is estimated for (:func:`mcmr.optimize.auto.memory_kind`)."""
    per_axis = [w for w in run.stiffness.weights.values() if not np.isscalar(w)]
    anisotropic = run.method.stiffness and any(len(set(map(float, w))) > 1 for w in per_axis)
    return auto_memory_kind(run.solver.kind, anisotropic)


def fit_solver_memory(run: RunConfig, scene: Scene) -> SolverConfig:
    """``run.solver``, or a windowed copy of it when the full solve's estimated memory exceeds
    ``limits.memory_gb`` and no window is set (logged as a warning;
    :func:`mcmr.core.limits.fit_window`), with the ``auto`` solver's banded hand-over kept only
    where it fits (:func:`mcmr.optimize.auto.fit_fallback`)."""
    s = run.solver
    kind = memory_kind(run)
    jobs = (os.cpu_count() or 1) if s.n_jobs == -1 else s.n_jobs
    choice = fit_window(
        run.limits, scene.n_frames, scene.n_joints, s.window, s.window_overlap, kind, jobs
    )
    if choice.window != s.window:
        log.warning("%s: %s", run.sequence.name, choice.message)
        s = dataclasses.replace(s, window=choice.window)
    share = run.limits.memory_gb * 2**30 / max(1, jobs if s.window else 1)
    return fit_fallback(s, scene.n_frames, scene.n_joints, share)


def capsule_radii(run: RunConfig, scene: Scene) -> np.ndarray:
    """(B,) capsule radius of each bone at scale 1 (``skeleton.bone_class`` ->
    ``skeleton.capsule_radius``), metres: the method's, never the metrics'."""
    return bone_capsule_radii(
        scene.joint_names, scene.bones, run.skeleton.bone_class, run.skeleton.capsule_radius,
        " (skeleton.capsule_radius; method.collisions needs one for every bone)",
    )  # fmt: skip


TIMED = ("t_pre", "t_retarget")


def solve_timed(run: RunConfig, scene: Scene) -> tuple[RetargetResult, np.ndarray]:
    """:func:`solve` ``run.timing.repeats`` times; timings become the mean over the repeats.

    Adds ``repeats``, ``<t>_std``, ``<t>_min``, ``<t>_max`` and ``repeats_identical`` (every
    repeat gave the same positions, bit for bit) to the stats.
    """
    runs = [solve(run, scene) for _ in range(run.timing.repeats)]
    result, lengths = runs[-1]
    stats = dict(result.stats)
    n = scene.n_frames
    for key in TIMED:
        t = np.array([r.stats[key] for r, _ in runs])
        stats[key], stats[f"{key}_std"] = float(t.mean()), float(t.std())
        stats[f"{key}_min"], stats[f"{key}_max"] = float(t.min()), float(t.max())
        stats[f"{key}_per_frame"] = stats[key] / n
    stats["t_total_per_frame"] = (stats["t_pre"] + stats["t_retarget"]) / n
    stats["repeats"] = len(runs)
    stats["repeats_identical"] = all(np.array_equal(r.positions, result.positions) for r, _ in runs)
    return RetargetResult(result.positions, stats, result.meshes), lengths


def quality_metrics(run: RunConfig, scene: Scene, result: RetargetResult, lengths) -> dict:
    """The quality metrics of ``result`` (positions only; see :mod:`mcmr.metrics.quality`)."""
    run = resolve_variant(run)
    run = dataclasses.replace(run, skeleton=complete_skeleton(run.skeleton, scene))
    sk = Skeletons(scene.joint_names, scene.parents, scene.character)
    spec = run.metrics.to_spec(run.skeleton)
    seq = run.sequence  # a trial's own thresholds, where its capture needs them
    spec = dataclasses.replace(
        spec,
        interaction_threshold=seq.interaction_threshold or spec.interaction_threshold,
        contact_threshold=seq.contact_threshold or spec.contact_threshold,
    )
    q = compute_metrics(result.positions, scene.positions, scene.fps, sk, lengths, spec)
    if seq.contact and len(seq.contact) >= 2 and scene.n_characters >= 2:
        q.update(contact_gap_metrics(result.positions, scene.positions, sk, seq.contact))
    q["interaction_threshold"] = spec.interaction_threshold
    q["contact_threshold"] = spec.contact_threshold
    return q


def job_metrics(
    run: RunConfig, scene: Scene, result: RetargetResult, quality: dict | None = None
) -> dict[str, Any]:
    """Flat metrics of one job: settings, sizes, timings, solver diagnostics and quality."""
    scales = run.target.scales or [1.0] * scene.n_characters
    out: dict[str, Any] = {
        "sequence": run.sequence.name,
        "sequence_kind": run.sequence.kind,
        "experiment": run.experiment_name,
        "method": run.method.name,
        "method_label": run.method.label,
        "mesh": run.method.mesh,
        "stiffness": run.method.stiffness,
        "n_neighbors": run.mesh.n_neighbors if run.method.mesh == "knn" else None,
        "scales": ",".join(f"{s:g}" for s in scales),
        "scale_max": float(max(scales)),
        "fps": scene.fps,
        "solver": run.solver.kind,
        "morph_steps": run.solver.morph_steps,
        "w_acc": run.solver.w_acc,
        "acceleration": run.solver.acceleration,
        "laplacian_target": run.solver.laplacian_target,
        "window": run.solver.window,
        "memory_estimate_gb": solve_bytes(scene.n_frames, scene.n_joints, memory_kind(run)) / 2**30,
        "memory_budget_gb": run.limits.memory_gb,
    }
    out.update({k: v for k, v in result.stats.items() if not isinstance(v, list | tuple)})
    out["joints_per_character"] = scene.n_joints / scene.n_characters
    if quality:
        out.update(quality)
        out["t_metrics_fraction"] = quality["t_metrics"] / (
            result.stats["t_pre"] + result.stats["t_retarget"] + quality["t_metrics"]
        )
    return out


def run_to_dir(
    run: RunConfig,
    out_dir: str | os.PathLike,
    scene: Scene | None = None,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Load (unless ``scene`` is given), retarget and write one job into ``out_dir``; returns its
    metrics (``extra`` is added to them, e.g. the job's overrides)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / RUN_CONFIG, OmegaConf.to_yaml(OmegaConf.structured(run)))
    # Every launcher and `mcmr reproduce` come through here: the BLAS thread count is the job's
    # own, not the worker process's (mcmr.core.threads).
    with fixed_blas_threads(run.blas_threads) as blas:
        resolved = resolve_variant(run)
        if resolved is not run:  # record the files the job reads (export reads them again)
            run = resolved
            atomic_write_text(out / RUN_CONFIG, OmegaConf.to_yaml(OmegaConf.structured(run)))
        if scene is None:
            scene = load_scene(run.sequence, run.skeleton, run.data_dir, run.limits)
        inferred = complete_skeleton(run.skeleton, scene)
        fitted = fit_solver_memory(run, scene)
        if inferred is not run.skeleton or fitted is not run.solver:  # record what the job used
            run = dataclasses.replace(run, skeleton=inferred, solver=fitted)
            atomic_write_text(out / RUN_CONFIG, OmegaConf.to_yaml(OmegaConf.structured(run)))
        result, lengths = solve_timed(run, scene)
        metrics = job_metrics(run, scene, result, quality_metrics(run, scene, result, lengths))
    metrics.update(blas)
    metrics.update(extra or {})
    write_outputs(out, scene, result, metrics)
    return metrics
