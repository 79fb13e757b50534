"""Quality metrics computed from positions alone.

Everything here reads the output positions, the source positions, the skeleton description and
the target bone lengths; nothing knows which method produced the motion. Units are SI (metres,
seconds, degrees for angles). Undefined values (e.g. no contacts in the source) are ``None``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from mcmr.body.geometry import segment_closest
from mcmr.body.kinematics import set_bone_lengths
from mcmr.core.conventions import FLOOR_HEIGHT, GROUND_AXES, UP_AXIS
from mcmr.core.errors import ConfigError
from mcmr.model.footplants import FootContactSpec, moving_slowly_near_floor, source_contacts
from mcmr.model.mesh import build_meshes, laplacian_weights
from mcmr.model.stiffness import STIFFNESS_CLASSES


@dataclass(frozen=True)
class MetricsSpec:
    """What the metrics need to know about the skeleton, and their thresholds.

    Attributes:
        stiffness: joint name -> stiffness class; a bone belongs to the class of the joint it
            hangs from (its parent), the joint that rotates it.
        end_effectors: joint names used for contacts.
        spine: joint names of the spine chain, root first (consecutive joints are bones).
        feet: joint names whose planted frames are checked for skating.
        bone_class: bone (child joint name) -> capsule class; radius: class -> metres.
        interaction_threshold: source distance (m) below which a cross-character joint pair counts.
        contact_threshold: end-effector distance (m) that counts as contact.
        approach_threshold: end-effector pairs of different characters that come closer than
            this (m) in the source are checked at their closest approach
            (:func:`approach_metrics`).
        penetration_depth: capsule overlap (m) above which a frame counts as penetrating.
        planted_speed: horizontal source foot speed (m/s) below which a foot is planted...
        planted_height: ...if it is also at most this far (m) above the floor.
        floor_height: floor along the up axis (m).
        knees, elbows: joint names whose flexion is measured (each must have exactly one child
            joint); empty: the flexion metrics are ``None``.
    """

    stiffness: Mapping[str, str] = field(default_factory=dict)
    end_effectors: Sequence[str] = ()
    spine: Sequence[str] = ()
    feet: Sequence[str] = ()
    bone_class: Mapping[str, str] = field(default_factory=dict)
    radius: Mapping[str, float] = field(default_factory=dict)
    interaction_threshold: float = 0.3
    contact_threshold: float = 0.2
    penetration_depth: float = 0.01
    planted_speed: float = 0.2
    planted_height: float = 0.1
    floor_height: float = FLOOR_HEIGHT
    knees: Sequence[str] = ()
    elbows: Sequence[str] = ()
    foot_contact: FootContactSpec | None = None
    approach_threshold: float = 0.25

    def __post_init__(self) -> None:
        for key in (
            "interaction_threshold",
            "contact_threshold",
            "penetration_depth",
            "planted_speed",
            "planted_height",
            "approach_threshold",
        ):
            v = getattr(self, key)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"metrics.{key} must be > 0, got {v!r}")
        for cls, r in self.radius.items():
            if not (np.isfinite(r) and r > 0):
                raise ConfigError(f"metrics.capsule_radius.{cls} must be > 0, got {r!r}")


@dataclass(frozen=True)
class Skeletons:
    """The stacked skeleton description of a scene (as stored in ``retargeted.npz``)."""

    joint_names: Sequence[str]
    parents: np.ndarray
    character: np.ndarray

    @property
    def bones(self) -> np.ndarray:
        child = np.flatnonzero(self.parents >= 0)
        return np.stack([child, self.parents[child]], axis=1)

    def joints_named(self, name: str) -> np.ndarray:
        """Stacked index of joint ``name`` in every character that has it."""
        return np.array([j for j, n in enumerate(self.joint_names) if n == name], dtype=int)

    @property
    def n_characters(self) -> int:
        return int(self.character.max()) + 1

    def of_character(self, c: int) -> np.ndarray:
        """Stacked indices of character ``c``'s joints."""
        return np.flatnonzero(self.character == c)


def _none_if_empty(x: np.ndarray, fn) -> float | None:
    return float(fn(x)) if x.size else None


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between vectors along the last axis, degrees (robust near 0 and 180)."""
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = (a * b).sum(-1)
    return np.degrees(np.arctan2(cross, dot))


def bone_length_metrics(out: np.ndarray, sk: Skeletons, lengths: np.ndarray) -> dict:
    b = sk.bones
    cur = np.linalg.norm(out[:, b[:, 0]] - out[:, b[:, 1]], axis=-1)
    err = np.abs(cur - lengths) / lengths
    return {"bone_err_max": float(err.max()), "bone_err_mean": float(err.mean())}


def _cross_pairs(sk: Skeletons) -> np.ndarray:
    """(P, 2) every pair of joints of different characters (i < j)."""
    cross = sk.character[:, None] != sk.character[None, :]
    iu = np.triu_indices(len(sk.character), 1)
    return np.stack(iu, axis=1)[cross[iu]]


def interaction_frames(src: np.ndarray, sk: Skeletons, threshold: float) -> np.ndarray:
    """(n,) bool: frames where some pair of joints of different characters is closer than
    ``threshold`` (m) in the source."""
    pairs = _cross_pairs(sk)
    if len(pairs) == 0:
        return np.zeros(src.shape[0], bool)
    d = np.linalg.norm(src[:, pairs[:, 0]] - src[:, pairs[:, 1]], axis=-1)
    return (d < threshold).any(axis=1)


def interaction_metrics(out: np.ndarray, src: np.ndarray, sk: Skeletons, spec: MetricsSpec):
    """Change of close cross-character joint distances, and end-effector contacts kept."""
    pairs = _cross_pairs(sk)
    d_src = np.linalg.norm(src[:, pairs[:, 0]] - src[:, pairs[:, 1]], axis=-1)
    d_out = np.linalg.norm(out[:, pairs[:, 0]] - out[:, pairs[:, 1]], axis=-1)
    close = d_src < spec.interaction_threshold
    change = np.abs(d_out - d_src)[close]
    eff = np.concatenate([sk.joints_named(n) for n in spec.end_effectors] or [np.zeros(0, int)])
    is_eff = np.zeros(len(sk.character), bool)
    is_eff[eff] = True
    eff_pair = is_eff[pairs[:, 0]] & is_eff[pairs[:, 1]]
    contact = (d_src < spec.contact_threshold) & eff_pair[None, :]
    kept = (d_out < spec.contact_threshold)[contact]
    return {
        "interaction_pairs": int(close.sum()),
        "interaction_err_mean": _none_if_empty(change, np.mean),
        "interaction_err_max": _none_if_empty(change, np.max),
        "contact_pairs": int(contact.sum()),
        "contact_kept": _none_if_empty(kept, np.mean),
    }


def approach_metrics(out: np.ndarray, src: np.ndarray, sk: Skeletons, spec: MetricsSpec):
    """End effectors of different characters that come within ``spec.approach_threshold`` in
    the source: at each pair's closest source frame, the change of their distance (m).
    ``approach_pairs`` (count), ``approach_change_max``, ``approach_change_mean`` (None: no
    such pair)."""
    pairs = _cross_pairs(sk)
    eff = np.concatenate([sk.joints_named(n) for n in spec.end_effectors] or [np.zeros(0, int)])
    is_eff = np.zeros(len(sk.character), bool)
    is_eff[eff] = True
    pairs = pairs[is_eff[pairs[:, 0]] & is_eff[pairs[:, 1]]]
    d_src = np.linalg.norm(src[:, pairs[:, 0]] - src[:, pairs[:, 1]], axis=-1)
    close = d_src.min(axis=0, initial=np.inf) < spec.approach_threshold if len(pairs) else []
    pairs, d_src = pairs[close], d_src[:, close]
    f = np.argmin(d_src, axis=0)
    d_out = np.linalg.norm(out[f, pairs[:, 0]] - out[f, pairs[:, 1]], axis=-1)
    change = np.abs(d_out - d_src[f, np.arange(len(pairs))])
    return {
        "approach_pairs": int(len(pairs)),
        "approach_change_max": _none_if_empty(change, np.max),
        "approach_change_mean": _none_if_empty(change, np.mean),
    }


def posture_metrics(out: np.ndarray, src: np.ndarray, sk: Skeletons, spec: MetricsSpec):
    """Bone direction change per stiffness class; spine bending and squash."""
    b = sk.bones
    ang = _angle_deg(out[:, b[:, 0]] - out[:, b[:, 1]], src[:, b[:, 0]] - src[:, b[:, 1]])
    res: dict = {}
    parent_cls = []
    for _, p in b:
        name = sk.joint_names[p]
        if name not in spec.stiffness:
            raise ConfigError(f"skeleton.stiffness: joint {name!r} has no stiffness class")
        parent_cls.append(spec.stiffness[name])
    parent_cls = np.array(parent_cls)
    bone_char = sk.character[b[:, 0]]
    C = sk.n_characters
    for cls in STIFFNESS_CLASSES:
        res[f"pose_dev_{cls}_deg"] = _none_if_empty(ang[:, parent_cls == cls], np.mean)
        for c in range(C):
            sel = (parent_cls == cls) & (bone_char == c)
            res[f"pose_dev_{cls}_deg_c{c}"] = _none_if_empty(ang[:, sel], np.mean)
    bends, squashes = [], []
    for c in range(C):
        # this character's spine joints, root first (several rigs: each has its own names)
        chain = sorted(k for name in spec.spine for k in sk.joints_named(name)
                       if sk.character[k] == c)  # fmt: skip
        if len(chain) < 2:
            if spec.spine:
                raise ConfigError(
                    f"skeleton.spine: fewer than two of {list(spec.spine)} in character {c}"
                )
            continue
        seg_o = np.diff(out[:, chain], axis=1)
        seg_s = np.diff(src[:, chain], axis=1)
        if len(chain) >= 3:
            bend = np.abs(
                _angle_deg(seg_o[:, 1:], seg_o[:, :-1]) - _angle_deg(seg_s[:, 1:], seg_s[:, :-1])
            )
            bends.append(bend.mean())
            res[f"spine_bend_deg_c{c}"] = float(bend.mean())
        ratio_o = np.linalg.norm(out[:, chain[-1]] - out[:, chain[0]], axis=-1) / np.linalg.norm(
            seg_o, axis=-1
        ).sum(1)
        ratio_s = np.linalg.norm(src[:, chain[-1]] - src[:, chain[0]], axis=-1) / np.linalg.norm(
            seg_s, axis=-1
        ).sum(1)
        sq = ratio_o / ratio_s
        squashes.append(sq.mean())
        res[f"spine_squash_c{c}"] = float(sq.mean())
    res["spine_bend_deg"] = float(np.mean(bends)) if bends else None
    res["spine_squash"] = float(np.mean(squashes)) if squashes else None
    return res


def _reference_mesh(src: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per frame: the source's Delaunay edges (E, 2) and their inverse-distance weights (E,)."""
    meshes, _ = build_meshes(src, "delaunay")
    return [(e, laplacian_weights(src[i], e)) for i, e in enumerate(meshes.edges)]


def reference_laplacian_energy(out: np.ndarray, src: np.ndarray, mesh=None) -> float:
    """Mean per joint and frame of 1/2 |M x - M v|^2 on the source's Delaunay mesh (m^2)."""
    mesh = _reference_mesh(src) if mesh is None else mesh
    total = 0.0
    for i, (e, w) in enumerate(mesh):
        diff = out[i] - src[i]
        lap = diff.copy()
        np.subtract.at(lap, e[:, 0], w[:, None] * diff[e[:, 1]])
        total += 0.5 * float((lap**2).sum())
    return total / (out.shape[0] * out.shape[1])


def scaled_laplacian_energy(
    out: np.ndarray, src: np.ndarray, sk: Skeletons, scale: np.ndarray, mesh=None
) -> float:
    """Laplacian energy (m^2) against scale-consistent targets, on the source's Delaunay mesh.

    The target Laplacian coordinate of joint j is sum_k w_jk f_jk (src_j - src_k), f_jk =
    ``scale[c]`` (C,) for an edge inside character c and 1 for an edge between characters; the
    energy is the mean over joints and frames of 1/2 |(out_j - sum_k w_jk out_k) - target_j|^2.
    Zero for a scaled copy of a single character's source.
    """
    mesh = _reference_mesh(src) if mesh is None else mesh
    total = 0.0
    for i, (e, w) in enumerate(mesh):
        ca, cb = sk.character[e[:, 0]], sk.character[e[:, 1]]
        f = np.where(ca == cb, scale[ca], 1.0)
        # Weights sum to 1 per joint, so out_j - sum_k w_jk out_k = sum_k w_jk (out_j - out_k).
        d = (out[i, e[:, 0]] - out[i, e[:, 1]]) - f[:, None] * (src[i, e[:, 0]] - src[i, e[:, 1]])
        r = np.zeros_like(out[i])
        np.add.at(r, e[:, 0], w[:, None] * d)
        total += 0.5 * float((r**2).sum())
    return total / (out.shape[0] * out.shape[1])


def smoothness_metrics(out: np.ndarray, src: np.ndarray, fps: float) -> dict:
    """RMS acceleration (m/s^2) and jerk (m/s^3) of the output, and their ratios to the source."""
    res = {}

    def rms(p: np.ndarray, order: int) -> float:
        return float(np.sqrt((np.diff(p, order, axis=0) ** 2).sum(-1).mean()) * fps**order)

    for name, order in (("accel", 2), ("jerk", 3)):
        if out.shape[0] <= order:
            res.update({f"{name}_rms": None, f"{name}_rms_source": None, f"{name}_ratio": None})
            continue
        o, s = rms(out, order), rms(src, order)
        res.update(
            {f"{name}_rms": o, f"{name}_rms_source": s, f"{name}_ratio": o / s if s else None}
        )
    return res


def ground_metrics(out: np.ndarray, src: np.ndarray, sk: Skeletons, spec: MetricsSpec, fps: float):
    """Deepest joint below the floor, and foot skating where the source foot is planted."""
    below = spec.floor_height - out[..., UP_AXIS]
    res = {
        "floor_penetration_max": float(max(below.max(), 0.0)),
        "floor_penetration_max_source": float(
            max((spec.floor_height - src[..., UP_AXIS]).max(), 0)
        ),
    }
    feet = np.concatenate([sk.joints_named(n) for n in spec.feet] or [np.zeros(0, int)])
    if len(feet) == 0 or out.shape[0] < 2:
        res["foot_skate"] = None
        return res
    g = list(GROUND_AXES)
    v_src = np.linalg.norm(np.diff(src[:, feet][..., g], axis=0), axis=-1) * fps
    v_out = np.linalg.norm(np.diff(out[:, feet][..., g], axis=0), axis=-1) * fps
    planted = moving_slowly_near_floor(
        src, feet, fps, spec.floor_height, spec.planted_speed, spec.planted_height
    )
    res["foot_planted_frames"] = int(planted.sum())
    res["foot_skate"] = _none_if_empty((v_out - v_src)[planted], np.mean)
    return res


def size_factors(src: np.ndarray, sk: Skeletons, lengths: np.ndarray) -> np.ndarray:
    """(C,) per character: sum of target bone lengths over sum of source bone lengths (mean over
    frames of the source's); 1.0 for a character without bones."""
    b = sk.bones
    C = sk.n_characters
    src_len = np.linalg.norm(src[:, b[:, 0]] - src[:, b[:, 1]], axis=-1).mean(axis=0)
    bc = sk.character[b[:, 0]]
    tot_src = np.bincount(bc, weights=src_len, minlength=C)
    tot_tgt = np.bincount(bc, weights=np.asarray(lengths, float), minlength=C)
    return np.divide(tot_tgt, tot_src, out=np.ones(C), where=tot_src > 0)


def scaled_reference(
    src: np.ndarray, sk: Skeletons, lengths: np.ndarray, scale: np.ndarray, floor: float
) -> np.ndarray:
    """(n, m, 3) the scaled reference (the SCMR baseline), metres.

    Every bone keeps its source direction and gets its target length; each root keeps its
    horizontal source path and its height above ``floor`` is multiplied by ``scale[c]`` (C,).
    Equals ``src`` for unit scales and source lengths.
    """
    roots = np.flatnonzero(sk.parents < 0)
    root_pos = src[:, roots].copy()
    s = scale[sk.character[roots]]
    root_pos[..., UP_AXIS] = floor + s[None, :] * (root_pos[..., UP_AXIS] - floor)
    return set_bone_lengths(src, sk.bones, np.asarray(lengths, float), roots, root_pos)


def _planted(src: np.ndarray, feet: np.ndarray, spec: MetricsSpec, fps: float) -> np.ndarray:
    """(n-1, F) bool: foot ``feet[k]`` is planted at frame i+1.

    With ``spec.foot_contact`` (the skeleton's, which mcmr's method holds), its hysteresis
    detection (:func:`mcmr.model.footplants.source_contacts`); otherwise source horizontal speed
    from
    frame i to i+1 below ``planted_speed`` and height at i+1 below ``planted_height``."""
    if spec.foot_contact is not None:
        return source_contacts(src, feet, fps, spec.foot_contact)[1:]
    return moving_slowly_near_floor(
        src, feet, fps, spec.floor_height, spec.planted_speed, spec.planted_height
    )


def _max_stance_slide(p: np.ndarray, planted: np.ndarray) -> float:
    """Largest horizontal distance (m) of a foot from where it was at its stance's first frame.

    ``p`` (T, F, 3) foot positions and ``planted`` (T, F) on the same frames; a stance is a
    maximal run of consecutive planted frames of one foot.
    """
    T = planted.shape[0]
    prev = np.vstack([np.zeros((1, planted.shape[1]), bool), planted[:-1]])
    starts = planted & ~prev
    first = np.maximum.accumulate(np.where(starts, np.arange(T)[:, None], 0), axis=0)
    g = list(GROUND_AXES)
    anchor = np.take_along_axis(p[..., g], first[..., None], axis=0)
    d = np.linalg.norm(p[..., g] - anchor, axis=-1)[planted]
    return float(d.max())


def foot_contact_metrics(
    out: np.ndarray,
    src: np.ndarray,
    ref: np.ndarray,
    sk: Skeletons,
    spec: MetricsSpec,
    fps: float,
) -> dict:
    """Per character, on the source's planted frames of each foot (see :func:`_planted`):
    output foot height against the scaled reference's (m), and foot slide within a stance (m).

    ``out``, ``src``, ``ref``: (n, m, 3). Keys ``foot_lift_max_c{c}``, ``foot_sink_max_c{c}``,
    ``foot_height_err_mean_c{c}``, ``foot_slide_c{c}``, ``foot_slide_source_c{c}``; ``None``
    for a character without planted frames.
    """
    keys = ("foot_lift_max", "foot_sink_max", "foot_height_err_mean", "foot_slide")
    res: dict = {}
    names = spec.foot_contact.joints if spec.foot_contact is not None else spec.feet
    feet = np.concatenate([sk.joints_named(n) for n in names] or [np.zeros(0, int)])
    for c in range(sk.n_characters):
        fc = feet[sk.character[feet] == c]
        planted = _planted(src, fc, spec, fps) if len(fc) and out.shape[0] >= 2 else None
        if planted is None or not planted.any():
            res.update({f"{k}_c{c}": None for k in (*keys, "foot_slide_source")})
            continue
        dh = (out[1:, fc, UP_AXIS] - ref[1:, fc, UP_AXIS])[planted]
        res[f"foot_lift_max_c{c}"] = max(0.0, float(dh.max()))  # 0.0 first: never -0.0
        res[f"foot_sink_max_c{c}"] = max(0.0, float((-dh).max()))
        res[f"foot_height_err_mean_c{c}"] = float(np.abs(dh).mean())
        res[f"foot_slide_c{c}"] = _max_stance_slide(out[1:, fc], planted)
        res[f"foot_slide_source_c{c}"] = _max_stance_slide(src[1:, fc], planted)
    return res


def height_metrics(
    out: np.ndarray,
    src: np.ndarray,
    ref: np.ndarray,
    sk: Skeletons,
    scale: np.ndarray,
    floor: float,
) -> dict:
    """Per character: lowest joint height (m above ``floor``) per frame in the output and in the
    scaled reference ``ref``, its lift (out - ref, m), and the root height ratio
    mean_i (y_root - floor) / (scale[c] (y_root_src - floor)). Arrays (n, m, 3)."""
    res: dict = {}
    roots = np.flatnonzero(sk.parents < 0)
    for c in range(sk.n_characters):
        jc = sk.of_character(c)
        low_o = out[:, jc, UP_AXIS].min(axis=1) - floor
        low_r = ref[:, jc, UP_AXIS].min(axis=1) - floor
        lift = low_o - low_r
        res[f"lowest_joint_height_mean_c{c}"] = float(low_o.mean())
        res[f"lowest_joint_height_ref_mean_c{c}"] = float(low_r.mean())
        res[f"lowest_joint_lift_max_c{c}"] = float(lift.max())
        res[f"lowest_joint_lift_mean_c{c}"] = float(lift.mean())
        rc = roots[sk.character[roots] == c]
        h_src = scale[c] * (src[:, rc, UP_AXIS] - floor)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = (out[:, rc, UP_AXIS] - floor) / h_src
        ratio = ratio[np.isfinite(ratio)]
        res[f"root_height_ratio_c{c}"] = _none_if_empty(ratio, np.mean)
    return res


def _hinge_joints(sk: Skeletons, names: Sequence[str], key: str) -> tuple[np.ndarray, ...]:
    """(joint, parent, child) stacked index arrays of the joints named ``names`` (every
    character that has them). Raises ConfigError unless each has a parent and one child."""
    js, ps, cs = [], [], []
    for name in names:
        found = sk.joints_named(name)
        if len(found) == 0:
            raise ConfigError(f"skeleton.{key}: no joint {name!r} in the skeleton")
        for j in found:
            kids = np.flatnonzero(sk.parents == j)
            if len(kids) != 1:
                kid_names = [sk.joint_names[k] for k in kids]
                raise ConfigError(
                    f"skeleton.{key}: joint {name!r} must have exactly one child joint in the "
                    f"kept skeleton, has {len(kids)} {kid_names}"
                )
            if sk.parents[j] < 0:
                raise ConfigError(f"skeleton.{key}: joint {name!r} is a root (no bone into it)")
            js.append(j)
            ps.append(sk.parents[j])
            cs.append(kids[0])
    return np.array(js, int), np.array(ps, int), np.array(cs, int)


def flexion(pos: np.ndarray, joint: np.ndarray, parent: np.ndarray, child: np.ndarray):
    """(n, J) flexion in degrees: angle between bone parent->joint and bone joint->child (0 =
    straight)."""
    return _angle_deg(pos[:, joint] - pos[:, parent], pos[:, child] - pos[:, joint])


def flexion_metrics(out: np.ndarray, src: np.ndarray, sk: Skeletons, spec: MetricsSpec) -> dict:
    """Knee and elbow flexion per character (degrees): output and source means, the change
    out - src (mean, max) and the share of (frame, joint) samples flexed > 30 deg more than in
    the source. ``None`` when the skeleton config names no such joints. Arrays (n, m, 3)."""
    res: dict = {}
    C = sk.n_characters
    for kind, names in (("knee", spec.knees), ("elbow", spec.elbows)):
        j, p, ch = _hinge_joints(sk, names, f"{kind}s")
        fo, fs = flexion(out, j, p, ch), flexion(src, j, p, ch)
        for c in range(C):
            sel = sk.character[j] == c
            d = (fo - fs)[:, sel]
            res[f"{kind}_flex_mean_deg_c{c}"] = _none_if_empty(fo[:, sel], np.mean)
            res[f"{kind}_flex_mean_deg_source_c{c}"] = _none_if_empty(fs[:, sel], np.mean)
            res[f"{kind}_flex_change_mean_deg_c{c}"] = _none_if_empty(d, np.mean)
            res[f"{kind}_flex_change_max_deg_c{c}"] = _none_if_empty(d, np.max)
            res[f"{kind}_flexed30_frac_c{c}"] = _none_if_empty(d > 30.0, np.mean)
    return res


def displacement_metrics(
    out: np.ndarray, ref: np.ndarray, sk: Skeletons, interacting: np.ndarray
) -> dict:
    """Per character: |out - ref| (m) over its joints and all frames (``disp_mean_c{c}``,
    ``disp_max_c{c}``) and over the frames where ``interacting`` (n,) is False
    (``disp_{mean,max}_outside_c{c}``; ``None`` if every frame interacts)."""
    d = np.linalg.norm(out - ref, axis=-1)
    res: dict = {}
    for c in range(sk.n_characters):
        dc = d[:, sk.of_character(c)]
        res[f"disp_mean_c{c}"] = float(dc.mean())
        res[f"disp_max_c{c}"] = float(dc.max())
        res[f"disp_mean_outside_c{c}"] = _none_if_empty(dc[~interacting], np.mean)
        res[f"disp_max_outside_c{c}"] = _none_if_empty(dc[~interacting], np.max)
    return res


def segment_distances(p0, p1, q0, q1) -> np.ndarray:
    """Closest distance between segments [p0,p1] and [q0,q1] (broadcast over leading axes)."""
    return segment_closest(p0, p1, q0, q1)[2]


def capsule_radii(
    joint_names, bones: np.ndarray, bone_class: Mapping[str, str],
    radius: Mapping[str, float], why: str = "",
) -> np.ndarray:  # fmt: skip
    """(B,) capsule radius of each bone (child joint's class -> radius), metres; a bone
    without a class or radius is a ConfigError naming it (``why``: who needs it)."""
    out = []
    for child, _ in bones:
        name = joint_names[child]
        cls = bone_class.get(name)
        if cls is None or cls not in radius:
            raise ConfigError(
                f"skeleton.bone_class: bone {name!r} has no capsule class with a radius "
                f"in metrics.capsule_radius{why}"
            )
        out.append(float(radius[cls]))
    return np.asarray(out)


def penetration_metrics(
    pos: np.ndarray,
    sk: Skeletons,
    spec: MetricsSpec,
    scale: np.ndarray | None = None,
    src: np.ndarray | None = None,
) -> tuple[float, float]:
    """(deepest capsule overlap between bones of different characters (m), fraction of frames
    deeper than ``spec.penetration_depth``); capsule radii times each character's size factor
    ``scale`` (C,; None: 1), as the bodies are scaled. With the source ``src``: the overlap
    beyond the source's own closeness (touch is not penetration): a pair whose axes are closer
    in the source than their radii may come as close as there, ``depth = min(r_a + r_b,
    d_src) - d``."""
    b = sk.bones
    radius = capsule_radii(sk.joint_names, b, spec.bone_class, spec.radius)
    bc = sk.character[b[:, 0]]
    if scale is not None:
        radius = radius * np.asarray(scale)[bc]
    ia, ib = np.nonzero(bc[:, None] < bc[None, :])
    if len(ia) == 0:
        return 0.0, 0.0
    d = segment_distances(pos[:, b[ia, 0]], pos[:, b[ia, 1]], pos[:, b[ib, 0]], pos[:, b[ib, 1]])
    allowed = radius[ia] + radius[ib]
    if src is not None:
        v = src
        allowed = np.minimum(
            allowed,
            segment_distances(v[:, b[ia, 0]], v[:, b[ia, 1]], v[:, b[ib, 0]], v[:, b[ib, 1]]),
        )
    depth = allowed - d
    per_frame = depth.max(axis=1)
    return float(max(per_frame.max(), 0.0)), float((per_frame > spec.penetration_depth).mean())


def compute_metrics(
    out: np.ndarray,
    src: np.ndarray,
    fps: float,
    skeletons: Skeletons,
    lengths: np.ndarray,
    spec: MetricsSpec,
) -> dict:
    """Every quality metric of ``out`` (n, m, 3) against ``src``; flat dict, SI units."""
    t0 = time.perf_counter()
    res: dict = {}
    res.update(bone_length_metrics(out, skeletons, lengths))
    res.update(interaction_metrics(out, src, skeletons, spec))
    res.update(approach_metrics(out, src, skeletons, spec))
    res.update(posture_metrics(out, src, skeletons, spec))
    mesh = _reference_mesh(src)
    res["laplacian_energy"] = reference_laplacian_energy(out, src, mesh)
    res.update(smoothness_metrics(out, src, fps))
    res.update(ground_metrics(out, src, skeletons, spec, fps))
    # Against the scaled reference (the SCMR baseline): squatting, floating, lifted partners.
    scale = size_factors(src, skeletons, lengths)
    ref = scaled_reference(src, skeletons, lengths, scale, spec.floor_height)
    res["laplacian_energy_scaled"] = scaled_laplacian_energy(out, src, skeletons, scale, mesh)
    res.update(foot_contact_metrics(out, src, ref, skeletons, spec, fps))
    res.update(height_metrics(out, src, ref, skeletons, scale, spec.floor_height))
    res.update(flexion_metrics(out, src, skeletons, spec))
    interacting = interaction_frames(src, skeletons, spec.interaction_threshold)
    res.update(displacement_metrics(out, ref, skeletons, interacting))
    if spec.radius:
        pm, pf = penetration_metrics(out, skeletons, spec, scale, src)
        pms, pfs = penetration_metrics(src, skeletons, spec)
        res.update(
            penetration_max=pm,
            penetration_frames=pf,
            penetration_max_source=pms,
            penetration_frames_source=pfs,
        )
    res["t_metrics"] = time.perf_counter() - t0
    return res


def contact_gap_metrics(
    out: np.ndarray, src: np.ndarray, sk: Skeletons, contact: Sequence[str]
) -> dict:
    """The sequence's contact joints (one name per character, e.g. the high-five's hands): at
    the source frame where they are closest, their distance in source and output and its
    change (m). Keys ``contact_frame``, ``contact_gap_source``, ``contact_gap``,
    ``contact_gap_change``."""
    idx = []
    for c, name in enumerate(contact[:2]):
        hit = [j for j in sk.joints_named(name) if sk.character[j] == c]
        if not hit:
            raise ConfigError(f"sequence.contact: no joint {name!r} in character {c}")
        idx.append(hit[0])
    d_src = np.linalg.norm(src[:, idx[0]] - src[:, idx[1]], axis=-1)
    f = int(np.argmin(d_src))
    d_out = float(np.linalg.norm(out[f, idx[0]] - out[f, idx[1]]))
    return {
        "contact_frame": f,
        "contact_gap_source": float(d_src[f]),
        "contact_gap": d_out,
        "contact_gap_change": abs(d_out - float(d_src[f])),
    }
