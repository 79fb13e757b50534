"""Typed schemas of the run configuration (values live in ``conf/*.yaml``).

:func:`parse_run_config` is the config gate: it merges a raw (Hydra/OmegaConf) config onto these
schemas, so an unknown key or a wrong type is reported with its full key, and value checks run
in the dataclasses' ``__post_init__``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from mcmr.core.checks import is_number, is_positive
from mcmr.core.conventions import (
    DEFAULT_HANDEDNESS,
    DEFAULT_UP_AXIS,
    HANDEDNESS,
    UP_AXES,
    check_choice,
)
from mcmr.core.errors import ConfigError
from mcmr.core.limits import Limits
from mcmr.core.threads import DEFAULT_BLAS_THREADS
from mcmr.metrics.quality import MetricsSpec
from mcmr.model.footplants import FootContactSpec
from mcmr.model.methods import Method
from mcmr.model.stiffness import PAPER_WEIGHTS, STIFFNESS_CLASSES
from mcmr.optimize.settings import SolverConfig

SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")
"""Names that become file names (sequences, characters): no path separators, no dots, no
white space; always used with ``fullmatch`` (``$`` would let a trailing newline through)."""


def is_safe_name(name: object) -> bool:
    """True if ``name`` is a string of letters, digits, '_' and '-' (at most 64, starting
    with a letter or digit): what may become a file name."""
    return isinstance(name, str) and SAFE_NAME.fullmatch(name) is not None


@dataclass
class CharacterFile:
    """One character's file, with optional per-character overrides of the sequence's loading.

    Attributes:
        name, file: the character and its motion file (``.bvh``, or ``.amc`` with its ``.asf``;
            relative to the data directory).
        drop_first_frame, unit, source_fps: None: the sequence's (``source_fps``: the file's
            own frame rate, see :class:`mcmr.io.motion_file.LoadOptions`). E.g. an AMC file has
            no T-pose row, so beside cgspeed BVH files (``drop_first_frame: true``) it needs
            ``drop_first_frame: false`` for the frame ranges to line up.
        rename, attach: joint renaming, and joints merged into a coincident non-parent joint
            (see ``LoadOptions``); e.g. the CMU ASF bone names to the cgspeed names and the
            clavicle starts merged into the neck base (:mod:`mcmr.io.asf`).
        start, stop: this file's frame range (None: the sequence's), e.g. to cut trials of
            different lengths to one.
        offset: (3,) metres added to every joint after loading: trials placed side by side.
        up_axis, handedness: this file's up axis and handedness (None: the sequence's).
    """

    name: str = "?"
    file: str = "?"
    drop_first_frame: bool | None = None
    unit: float | None = None
    source_fps: float | None = None
    rename: dict[str, str] | None = None
    attach: dict[str, str] | None = None
    start: int | None = None
    stop: int | None = None
    offset: list[float] | None = None
    up_axis: str | None = None
    handedness: str | None = None

    def validate(self) -> None:
        key0 = f"sequence.characters[{self.name}]"
        if not is_safe_name(self.name):
            raise ConfigError(
                f"sequence.characters: name {self.name!r} must be letters, digits, '_' or '-' "
                f"(at most 64; it names the exported files)"
            )
        for key in ("unit", "source_fps"):
            v = getattr(self, key)
            if v is not None and not is_positive(v):
                raise ConfigError(f"{key0}.{key} must be a finite number > 0, got {v}")
        if self.start is not None and self.start < 0:
            raise ConfigError(f"{key0}.start must be >= 0, got {self.start}")
        if self.offset is not None and (
            len(self.offset) != 3 or not all(abs(float(v)) < 1e4 for v in self.offset)
        ):
            raise ConfigError(f"{key0}.offset must be 3 numbers (metres), got {self.offset}")

    def load_options(self, base: Any) -> Any:
        """``base`` (a :class:`~mcmr.io.motion_file.LoadOptions`) with this file's overrides."""
        import dataclasses

        over: dict[str, Any] = {
            k: getattr(self, k)
            for k in (
                "drop_first_frame",
                "unit",
                "source_fps",
                "start",
                "stop",
                "up_axis",
                "handedness",
            )  # fmt: skip
            if getattr(self, k) is not None
        }
        if self.rename is not None:
            over["rename"] = dict(self.rename)
        if self.attach is not None:
            over["attach"] = dict(self.attach)
        return dataclasses.replace(base, **over)


VARIANT_RIGS = ("smpl_like", "lab_like")


@dataclass
class VariantConfig:
    """A stress variant of a sequence's capture (``experiment=stress``;
    :mod:`mcmr.experiments.variants`):
    files rewritten as another lab would deliver them, read back through the same route a
    user's files take (no skeleton config names them).

    Attributes:
        rig: the first character's file rewritten as another rig: 'smpl_like' (22 joints, no
            head end, SMPL-like names) or 'lab_like' (27 joints, four spine joints, finger ends).
        z_up_metres: every file rewritten Z-up in metres (read with unit 1, up axis z).
        approach: the last character moved toward the first (horizontally, on every frame)
            until their closest bones' capsules (typical limb radius 0.06 m; bones to hands and
            toes left out) overlap by ``approach_overlap`` metres at their closest frame
            (:func:`mcmr.experiments.pipeline.approach_shift`); applied as the character's
            ``offset``.
        approach_overlap: metres.
        lying: the last character's file rewritten lying on the floor (turned a quarter about
            the horizontal X axis through its root on every frame, its lowest point on the
            floor: :func:`mcmr.experiments.variants.lie_down`).
    """

    rig: str | None = None
    z_up_metres: bool = False
    approach: bool = False
    approach_overlap: float = 0.02
    lying: bool = False

    @property
    def active(self) -> bool:
        return bool(self.rig or self.z_up_metres or self.approach or self.lying)

    def validate(self) -> None:
        if self.rig is not None and self.rig not in VARIANT_RIGS:
            raise ConfigError(f"sequence.variant.rig must be null or one of {VARIANT_RIGS}")
        if not (np.isfinite(self.approach_overlap) and 0 <= self.approach_overlap < 1):
            raise ConfigError("sequence.variant.approach_overlap must be in [0, 1) metres")


@dataclass
class SequenceConfig:
    """One multi-person trial: files (relative to the data directory), range, rate, units."""

    name: str = "?"
    kind: str = "simple"
    characters: list[CharacterFile] = field(default_factory=list)
    unit: float = 1.0
    up_axis: str = DEFAULT_UP_AXIS
    handedness: str = DEFAULT_HANDEDNESS
    drop_first_frame: bool = False
    start: int = 0
    stop: int | None = None
    fps: float | None = None
    contact: list[str] | None = None
    loop_to: int | None = None
    interaction_threshold: float | None = None
    contact_threshold: float | None = None
    variant: VariantConfig = field(default_factory=VariantConfig)

    def validate(self) -> None:
        if not is_safe_name(self.name):
            raise ConfigError(
                f"sequence.name {self.name!r} must be letters, digits, '_' or '-' (at most 64, "
                "starting with a letter or digit; it names the report's files)"
            )
        self.variant.validate()
        for key in ("interaction_threshold", "contact_threshold"):
            v = getattr(self, key)
            if v is not None and not is_positive(v):
                raise ConfigError(
                    f"sequence.{key} must be null or a finite number > 0 metres, got {v}"
                )
        if self.loop_to is not None and self.loop_to < 2:
            raise ConfigError(f"sequence.loop_to must be null or >= 2 frames, got {self.loop_to}")
        if len(self.characters) < 1:
            raise ConfigError(f"sequence.characters of {self.name!r} is empty")
        for c in self.characters:
            c.validate()
        if not is_positive(self.unit):
            raise ConfigError(f"sequence.unit must be a finite number > 0, got {self.unit}")
        for key, v in [("sequence.up_axis", self.up_axis)] + [
            (f"sequence.characters[{c.name}].up_axis", c.up_axis) for c in self.characters
        ]:
            if v is not None:
                check_choice(v, UP_AXES, key)
        for key, v in [("sequence.handedness", self.handedness)] + [
            (f"sequence.characters[{c.name}].handedness", c.handedness) for c in self.characters
        ]:
            if v is not None:
                check_choice(v, HANDEDNESS, key)
        if self.fps is not None and not is_positive(self.fps):
            raise ConfigError(f"sequence.fps must be a finite number > 0, got {self.fps}")
        if self.start < 0 or (self.stop is not None and self.stop <= self.start):
            raise ConfigError(
                f"sequence.start/stop must satisfy 0 <= start < stop, got {self.start}, {self.stop}"
            )


@dataclass
class SkeletonConfig:
    """Joint selection, stiffness classes and end effectors of one source skeleton.

    Attributes (beyond the body-part maps, each inferred from the topology when left empty:
    :mod:`mcmr.body.topology`):
        infer_joints: choose the joints to keep from each file's tree (the length rule of
            :mod:`mcmr.body.topology`) instead of ``drop``/``end_sites``; a file that ``drop`` or
            ``end_sites`` name joints it does not have gets its joints inferred too (logged).
        capsule_radius: radius per capsule class (metres, for a body at scale 1): what the
            method keeps apart (``method.collisions``); the metrics measure with their own
            ``metrics.capsule_radius`` where it is set, else these.
    """

    name: str = "?"
    infer_joints: bool = False
    drop: list[str] = field(default_factory=list)
    end_sites: list[str] = field(default_factory=list)
    merge_coincident: bool = True
    floor_height: float = 0.0
    stiffness: dict[str, str] = field(default_factory=dict)
    end_effectors: list[str] = field(default_factory=list)
    spine: list[str] = field(default_factory=list)
    feet: list[str] = field(default_factory=list)
    knees: list[str] = field(default_factory=list)
    elbows: list[str] = field(default_factory=list)
    bone_class: dict[str, str] = field(default_factory=dict)
    capsule_radius: dict[str, float] = field(default_factory=dict)
    foot_contact: FootContactSpec = field(default_factory=FootContactSpec)

    def validate(self) -> None:
        self.foot_contact.validate()
        if not is_number(self.floor_height):
            raise ConfigError(
                f"skeleton.floor_height must be a finite number (m), got {self.floor_height}"
            )
        for cls, r in self.capsule_radius.items():
            if not (np.isfinite(r) and 0 < r < 10):
                raise ConfigError(f"skeleton.capsule_radius.{cls} must be in (0, 10) m, got {r!r}")
        for joint, cls in self.stiffness.items():
            if cls not in STIFFNESS_CLASSES:
                raise ConfigError(
                    f"skeleton.stiffness.{joint}: class must be one of {STIFFNESS_CLASSES}, "
                    f"got {cls!r}"
                )


@dataclass
class MeshConfig:
    n_neighbors: int = 12

    def validate(self) -> None:
        if self.n_neighbors < 1:
            raise ConfigError(f"mesh.n_neighbors must be >= 1, got {self.n_neighbors}")


@dataclass
class StiffnessConfig:
    weights: dict[str, Any] = field(default_factory=lambda: dict(PAPER_WEIGHTS))


MethodConfig = Method
"""A method (``conf/method/*.yaml``): :class:`mcmr.model.methods.Method` is its own schema."""


@dataclass
class MetricsConfig:
    """Thresholds of the quality metrics and capsule radii per bone class (metres); the
    defaults are :class:`mcmr.metrics.quality.MetricsSpec`'s (stated there only)."""

    interaction_threshold: float = MetricsSpec.interaction_threshold
    contact_threshold: float = MetricsSpec.contact_threshold
    penetration_depth: float = MetricsSpec.penetration_depth
    planted_speed: float = MetricsSpec.planted_speed
    planted_height: float = MetricsSpec.planted_height
    approach_threshold: float = MetricsSpec.approach_threshold
    capsule_radius: dict[str, float] = field(default_factory=dict)

    def validate(self) -> None:
        self.to_spec(SkeletonConfig())

    def to_spec(self, skel: SkeletonConfig) -> MetricsSpec:
        return MetricsSpec(
            stiffness=dict(skel.stiffness),
            end_effectors=tuple(skel.end_effectors),
            spine=tuple(skel.spine),
            feet=tuple(skel.feet),
            knees=tuple(skel.knees),
            foot_contact=skel.foot_contact if skel.foot_contact.joints else None,
            elbows=tuple(skel.elbows),
            bone_class=dict(skel.bone_class),
            radius=dict(self.capsule_radius or skel.capsule_radius),
            interaction_threshold=self.interaction_threshold,
            contact_threshold=self.contact_threshold,
            penetration_depth=self.penetration_depth,
            planted_speed=self.planted_speed,
            planted_height=self.planted_height,
            approach_threshold=self.approach_threshold,
            floor_height=skel.floor_height,
        )


@dataclass
class TargetConfig:
    scales: list[float] | None = None
    bone_lengths: dict[str, dict[str, float]] | None = None


@dataclass
class TimingConfig:
    """How timings are measured: each job solves ``repeats`` times and reports the mean."""

    repeats: int = 1

    def validate(self) -> None:
        if self.repeats < 1:
            raise ConfigError(f"timing.repeats must be >= 1, got {self.repeats}")


@dataclass
class RunConfig:
    """Everything one ``mcmr run`` job needs."""

    sequence: SequenceConfig = field(default_factory=SequenceConfig)
    skeleton: SkeletonConfig = field(default_factory=SkeletonConfig)
    mesh: MeshConfig = field(default_factory=MeshConfig)
    stiffness: StiffnessConfig = field(default_factory=StiffnessConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    method: MethodConfig = field(default_factory=MethodConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
    data_dir: str = "data"
    experiment_name: str | None = None
    resume: bool = False
    blas_threads: int = DEFAULT_BLAS_THREADS
    limits: Limits = field(default_factory=Limits)

    def validate(self) -> None:
        if self.blas_threads < 1:
            raise ConfigError(f"blas_threads must be >= 1, got {self.blas_threads}")
        lim, seq = self.limits, self.sequence
        if seq.loop_to is not None and seq.loop_to > lim.max_frames:
            raise ConfigError(
                f"sequence.loop_to = {seq.loop_to} exceeds limits.max_frames = {lim.max_frames}"
            )
        for key, v in [("sequence.fps", seq.fps)] + [
            (f"sequence.characters[{c.name}].source_fps", c.source_fps) for c in seq.characters
        ]:
            if v is not None and v > lim.max_fps:
                raise ConfigError(f"{key} = {v:g} exceeds limits.max_fps = {lim.max_fps:g}")


def parse_run_config(cfg: DictConfig | dict) -> RunConfig:
    """Validate a raw config against :class:`RunConfig`; errors name the offending key."""
    plain = OmegaConf.to_container(cfg, resolve=False) if isinstance(cfg, DictConfig) else cfg
    raw = OmegaConf.create({k: v for k, v in plain.items() if k != "hydra"})
    try:
        merged = OmegaConf.merge(OmegaConf.structured(RunConfig), raw)
        run: RunConfig = OmegaConf.to_object(merged)  # type: ignore[assignment]
    except ConfigError:
        raise
    except OmegaConfBaseException as e:
        key = getattr(e, "full_key", None)
        msg = str(e).splitlines()[0]
        raise ConfigError(f"config key {key!r}: {msg}" if key else f"config: {msg}") from None
    for part in (run, run.sequence, run.skeleton, run.mesh, run.metrics, run.timing):
        part.validate()
    return run
