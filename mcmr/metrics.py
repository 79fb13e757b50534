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

from mcmr.conventions import FLOOR_HEIGHT, GROUND_AXES, UP_AXIS
from mcmr.errors import ConfigError
from mcmr.mesh import build_meshes, laplacian_weights
from mcmr.stiffness import STIFFNESS_CLASSES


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
        penetration_depth: capsule overlap (m) above which a frame counts as penetrating.
        planted_speed: horizontal source foot speed (m/s) below which a foot is planted...
        planted_height: ...if it is also at most this far (m) above the floor.
        floor_height: floor along the up axis (m).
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

    def __post_init__(self) -> None:
        for key in (
            "interaction_threshold",
            "contact_threshold",
            "penetration_depth",
            "planted_speed",
            "planted_height",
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


def interaction_metrics(out: np.ndarray, src: np.ndarray, sk: Skeletons, spec: MetricsSpec):
    """Change of close cross-character joint distances, and end-effector contacts kept."""
    cross = sk.character[:, None] != sk.character[None, :]
    iu = np.triu_indices(len(sk.character), 1)
    pairs = np.stack(iu, axis=1)[cross[iu]]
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
    for cls in STIFFNESS_CLASSES:
        res[f"pose_dev_{cls}_deg"] = _none_if_empty(ang[:, parent_cls == cls], np.mean)
    bends, squashes = [], []
    C = int(sk.character.max()) + 1
    for c in range(C):
        chain = []
        for name in spec.spine:
            j = [k for k in sk.joints_named(name) if sk.character[k] == c]
            if not j:
                raise ConfigError(f"skeleton.spine: joint {name!r} missing in character {c}")
            chain.append(j[0])
        if len(chain) < 2:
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


def reference_laplacian_energy(out: np.ndarray, src: np.ndarray) -> float:
    """Mean per joint and frame of 1/2 |M x - M v|^2 on the source's Delaunay mesh (m^2)."""
    meshes, _ = build_meshes(src, "delaunay")
    total = 0.0
    for i, e in enumerate(meshes.edges):
        w = laplacian_weights(src[i], e)
        diff = out[i] - src[i]
        lap = diff.copy()
        np.subtract.at(lap, e[:, 0], w[:, None] * diff[e[:, 1]])
        total += 0.5 * float((lap**2).sum())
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
    h = src[1:, feet, UP_AXIS] - spec.floor_height
    planted = (v_src < spec.planted_speed) & (h < spec.planted_height)
    res["foot_planted_frames"] = int(planted.sum())
    res["foot_skate"] = _none_if_empty((v_out - v_src)[planted], np.mean)
    return res


def segment_distances(p0, p1, q0, q1) -> np.ndarray:
    """Closest distance between segments [p0,p1] and [q0,q1] (broadcast over leading axes)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = (d1 * d1).sum(-1)
    e = (d2 * d2).sum(-1)
    f = (d2 * r).sum(-1)
    c = (d1 * r).sum(-1)
    b = (d1 * d2).sum(-1)
    eps = 1e-12
    denom = a * e - b * b
    s = np.where(denom > eps, np.clip((b * f - c * e) / np.maximum(denom, eps), 0, 1), 0.0)
    t = np.where(e > eps, (b * s + f) / np.maximum(e, eps), 0.0)
    # Clamp t to [0, 1] and recompute s for the clamped t (standard closest-point algorithm).
    t_lo, t_hi = t < 0, t > 1
    t = np.clip(t, 0, 1)
    s = np.where(t_lo, np.clip(-c / np.maximum(a, eps), 0, 1), s)
    s = np.where(t_hi, np.clip((b - c) / np.maximum(a, eps), 0, 1), s)
    cp = p0 + s[..., None] * d1
    cq = q0 + t[..., None] * d2
    return np.linalg.norm(cp - cq, axis=-1)


def penetration_metrics(pos: np.ndarray, sk: Skeletons, spec: MetricsSpec) -> tuple[float, float]:
    """(deepest capsule overlap between bones of different characters (m), fraction of frames
    deeper than ``spec.penetration_depth``)."""
    b = sk.bones
    radius = []
    for child, _ in b:
        name = sk.joint_names[child]
        cls = spec.bone_class.get(name)
        if cls is None or cls not in spec.radius:
            raise ConfigError(
                f"skeleton.bone_class: bone {name!r} has no capsule class with a radius "
                f"in metrics.capsule_radius"
            )
        radius.append(spec.radius[cls])
    radius = np.asarray(radius)
    bc = sk.character[b[:, 0]]
    ia, ib = np.nonzero(bc[:, None] < bc[None, :])
    if len(ia) == 0:
        return 0.0, 0.0
    d = segment_distances(pos[:, b[ia, 0]], pos[:, b[ia, 1]], pos[:, b[ib, 0]], pos[:, b[ib, 1]])
    depth = radius[ia] + radius[ib] - d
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
    res.update(posture_metrics(out, src, skeletons, spec))
    res["laplacian_energy"] = reference_laplacian_energy(out, src)
    res.update(smoothness_metrics(out, src, fps))
    res.update(ground_metrics(out, src, skeletons, spec, fps))
    if spec.radius:
        pm, pf = penetration_metrics(out, skeletons, spec)
        pms, pfs = penetration_metrics(src, skeletons, spec)
        res.update(
            penetration_max=pm,
            penetration_frames=pf,
            penetration_max_source=pms,
            penetration_frames_source=pfs,
        )
    res["t_metrics"] = time.perf_counter() - t0
    return res
