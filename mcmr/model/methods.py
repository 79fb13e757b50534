"""The retargeting methods: the paper's four scenarios, the single-character baseline, and
mcmr's own method (the paper's DB-WS with scale-consistent targets, foot contacts, the floor and
collisions; each part its own switch)."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

from mcmr.core.errors import ConfigError
from mcmr.model.mesh import MESH_KINDS

LAPLACIAN_KINDS = ("paper", "scaled", "scaled_previous")
CROSS_SCALES = ("one", "mean")


@dataclass
class Method:
    """A method: which interaction mesh, whether joint stiffness is used, and mcmr's own parts.

    Also the config schema of ``conf/method/*.yaml`` (values checked on construction).

    Attributes:
        name, label: the method's key and its label in tables and figures.
        mesh: 'delaunay', 'knn' or 'none' (the SCMR baseline, no interaction mesh).
        stiffness: stiffness-weighted Laplacian.
        laplacian: 'paper' (targets as ``solver.laplacian_target`` says), 'scaled'
            (scale-consistent: an edge inside one character is scaled by that character's
            size factor at the morph step) or 'scaled_previous' (the previous step's result,
            scaled by each character's growth since; docs/method.md).
        cross_scale: with 'scaled', the factor of an edge between two characters: 'one'
            (the source's offset) or 'mean' (the mean of the two factors).
        contacts: hold the source's planted feet on the (scaled) floor, without sliding.
        floor: no joint of any character below the floor (inequality, active set).
        collisions: no capsule of one character inside another's (inequality, active set).
        slide_weight: weight of the no-sliding term of planted feet (per-frame differences, m),
            divided by s^2 for a character of size factor s < 1
            (:func:`mcmr.energy.terms.slide_weights`).
        interaction_contacts: end effectors of different characters in contact in the source
            keep their source offset (a soft term of weight ``interaction_weight``).
        pin_weight: the root pin's weight for this method (None: ``solver.pin_weight``).
        contact_distance: end effectors of different characters closer than this fraction of
            the characters' span (their longest joint-to-joint path, about 1.25 standing
            heights: 0.13 is 0.27 m for a 1.7 m person) in the source are in contact
            (``interaction_contacts``), unless the sequence sets ``contact_threshold`` in
            metres; the pair the sequence declares (``sequence.contact``) is kept near its
            closest approach whatever its distance.
        lift: no character rises above its scaled source height over the floor: on every
            frame, the joint of each character that is lowest in the source stays at most
            ``lift_margin`` (m) above its source height scaled about the floor (inequality);
            with ``lift_height`` (m), only on the frames where that joint is at most this high
            above the floor in the source (a carried or jumping character may be lifted).
        touch: bone pairs of different characters may come as close as their axes are in the
            source (touching hands, a body on a back), where that is closer than their capsule
            radii (``collisions``): touch is not penetration.
        anchor_weight, anchor_distance: an unscaled character away from every other one stays
            its source: each joint pulled to its source position with this weight (m^-2, as
            the deformation term), ramped from 0 where the character comes within
            ``anchor_distance[0]`` (m) of another one in the source to the full weight beyond
            ``anchor_distance[1]`` (:class:`mcmr.energy.terms.AnchorTerm`; 0: off).
        curvature_after: a final step not converged after this many linearisations goes on
            with SQP steps: the bones' curvature (their multipliers, clipped at zero) added to
            the energy, solved by the exact banded solver (None: never; the paper's iteration).
        merit: a step the bone-error backtracking would cut to a quarter or less is judged
            instead by an exact-penalty merit function (energy plus multiplier-weighted bone
            and constraint violations), and taken where that falls (:mod:`mcmr.optimize.merit`;
            False: the paper's monotone backtracking alone).
        leg_weight: each leg's hip-to-ankle distance (with hard bones: its knee flexion) held
            at the source's scaled with the character, soft with this weight (m^-2), its
            direction following the solve (:class:`mcmr.energy.terms.LegTerm`; the legs are
            the knees of the skeleton config, or inferred; 0: off).
        terms: further energy terms by name and weight, each one file in :mod:`mcmr.energy`
            registered with :func:`mcmr.energy.terms.register_term` (e.g.
            ``+method.terms.velocity=0.5``: :mod:`mcmr.energy.velocity`); a weight of 0 is off.
        constraints: further hard constraints by name and value, each one file in
            :mod:`mcmr.energy` registered with
            :func:`mcmr.energy.constraints.register_constraint` (e.g.
            ``+method.constraints.ceiling=2.6``: :mod:`mcmr.energy.ceiling`).
    """

    name: str = "db_ws"
    mesh: str = "knn"
    stiffness: bool = True
    label: str = "DB-WS"
    laplacian: str = "paper"
    cross_scale: str = "one"
    contacts: bool = False
    floor: bool = False
    collisions: bool = False
    slide_weight: float = 1000.0
    interaction_contacts: bool = False
    interaction_weight: float = 10.0
    pin_weight: float | None = None
    contact_distance: float = 0.13
    lift: bool = False
    lift_margin: float = 0.01
    lift_height: float | None = None
    touch: bool = False
    curvature_after: int | None = None
    merit: bool = False
    anchor_weight: float = 0.0
    anchor_distance: tuple[float, float] = (0.3, 0.8)
    leg_weight: float = 0.0
    terms: dict[str, float] = field(default_factory=dict)
    constraints: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.mesh not in (*MESH_KINDS, "none"):
            raise ConfigError(
                f"method.mesh must be one of {(*MESH_KINDS, 'none')}, got {self.mesh!r}"
            )
        if self.laplacian not in LAPLACIAN_KINDS:
            raise ConfigError(
                f"method.laplacian must be one of {LAPLACIAN_KINDS}, got {self.laplacian!r}"
            )
        if self.cross_scale not in CROSS_SCALES:
            raise ConfigError(
                f"method.cross_scale must be one of {CROSS_SCALES}, got {self.cross_scale!r}"
            )
        if self.curvature_after is not None and not (0 <= self.curvature_after < 10**6):
            raise ConfigError(
                f"method.curvature_after must be null or >= 0, got {self.curvature_after!r}"
            )
        if self.pin_weight is not None and not (0 < self.pin_weight < float("inf")):
            raise ConfigError(f"method.pin_weight must be null or > 0, got {self.pin_weight!r}")
        near, far = (float(v) for v in self.anchor_distance)
        if not (0 <= near < far < 100):
            raise ConfigError(
                f"method.anchor_distance must be [near, far] metres with 0 <= near < far, got "
                f"{list(self.anchor_distance)}"
            )
        self.anchor_distance = (near, far)
        if self.lift_height is not None and not (0 < self.lift_height < 100):
            raise ConfigError(f"method.lift_height must be null or > 0 m, got {self.lift_height!r}")
        for key in (
            "slide_weight", "interaction_weight", "contact_distance", "lift_margin",
            "anchor_weight", "leg_weight",
        ):  # fmt: skip
            v = getattr(self, key)
            if not (v >= 0 and v < float("inf")):
                raise ConfigError(f"method.{key} must be a number >= 0, got {v!r}")
        self.terms = dict(self.terms)
        for key, v in self.terms.items():
            if not (isinstance(v, int | float) and 0 <= v < float("inf")):
                raise ConfigError(f"method.terms.{key} must be a weight >= 0, got {v!r}")
        self.constraints = dict(self.constraints)
        for key, v in self.constraints.items():
            if not (isinstance(v, int | float) and abs(v) < float("inf")):
                raise ConfigError(f"method.constraints.{key} must be a finite number, got {v!r}")

    @property
    def is_baseline(self) -> bool:
        return self.mesh == "none"

    @property
    def is_paper(self) -> bool:
        """The paper's formulation: none of mcmr's own parts switched on."""
        own = (self.contacts, self.floor, self.collisions, self.interaction_contacts, self.lift)
        return self.laplacian == "paper" and not any(own)


MESH_METHODS = ("srp_wos", "srp_ws", "db_wos", "db_ws")
METHODS = (*MESH_METHODS, "scmr", "mcmr")
"""The paper's four methods, its baseline and mcmr's (each ``conf/method/<name>.yaml``; the
ablations there extend them)."""


def _method_node(name: str, seen: tuple[str, ...] = ()) -> tuple[dict, str | None]:
    """``conf/method/<name>.yaml`` merged over the method files its defaults list names, and
    the stiffness config its defaults list selects (``override /stiffness...: X``), if any."""
    from omegaconf import OmegaConf

    from mcmr.core.paths import conf_dir

    path = conf_dir() / "method" / f"{name}.yaml"
    if not path.is_file() or name in seen:
        known = sorted(p.stem for p in (conf_dir() / "method").glob("*.yaml"))
        raise ConfigError(f"method.name must be one of {known}, got {name!r}")
    node = OmegaConf.to_container(OmegaConf.load(path))
    merged: dict = {}
    stiffness = None
    for entry in node.pop("defaults", []) or []:
        if isinstance(entry, str) and entry != "_self_":
            base, base_stiffness = _method_node(entry, (*seen, name))
            merged.update(base)
            stiffness = base_stiffness or stiffness
        elif isinstance(entry, dict):
            for key, value in entry.items():
                if "/stiffness" in key:
                    stiffness = value
    merged.update(node)
    return merged, stiffness


def get_method(name: str) -> Method:
    """The method ``conf/method/<name>.yaml`` describes (its defaults list followed): the same
    settings ``mcmr run method=<name>`` uses (tested)."""
    fields, _ = _method_node(name)
    return Method(**fields)


def method_stiffness(name: str) -> dict:
    """The stiffness class weights ``method=<name>`` runs with: the stiffness config its
    defaults list selects, else the run's default (``conf/stiffness/paper.yaml``)."""
    from omegaconf import OmegaConf

    from mcmr.core.paths import conf_dir

    _, choice = _method_node(name)
    from mcmr.model.stiffness import PAPER_WEIGHTS

    path = conf_dir() / "stiffness" / f"{choice or 'paper'}.yaml"
    node = OmegaConf.to_container(OmegaConf.load(path)) or {}
    return {**PAPER_WEIGHTS, **(node.get("weights") or {})}  # over the schema's default


@functools.cache
def method_label(name: str) -> str:
    """The label of ``method=<name>`` in tables, figures and pages (its file's ``label``; the
    name itself for a method no file describes, e.g. one of an old sweep)."""
    try:
        return get_method(name).label
    except ConfigError:
        return name
