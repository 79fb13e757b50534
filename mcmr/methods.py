"""The retargeting methods: the paper's four scenarios, the single-character baseline, and
mcmr's own method (the paper's DB-WS with scale-consistent targets, foot contacts, the floor and
collisions; each part its own switch)."""

from __future__ import annotations

from dataclasses import dataclass

from mcmr.errors import ConfigError
from mcmr.mesh import MESH_KINDS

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
        slide_weight: weight of the no-sliding term of planted feet (per-frame differences, m).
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
            ``lift_margin`` (m) above its source height scaled about the floor (inequality).
        touch: bone pairs of different characters may come as close as their axes are in the
            source (touching hands, a body on a back), where that is closer than their capsule
            radii (``collisions``): touch is not penetration.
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
    touch: bool = False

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
        if self.pin_weight is not None and not (0 < self.pin_weight < float("inf")):
            raise ConfigError(f"method.pin_weight must be null or > 0, got {self.pin_weight!r}")
        for key in ("slide_weight", "interaction_weight", "contact_distance", "lift_margin"):
            v = getattr(self, key)
            if not (v >= 0 and v < float("inf")):
                raise ConfigError(f"method.{key} must be a number >= 0, got {v!r}")

    @property
    def is_baseline(self) -> bool:
        return self.mesh == "none"

    @property
    def is_paper(self) -> bool:
        """The paper's formulation: none of mcmr's own parts switched on."""
        own = (self.contacts, self.floor, self.collisions, self.interaction_contacts, self.lift)
        return self.laplacian == "paper" and not any(own)


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("srp_wos", "delaunay", False, "SRP-WOS"),
        Method("srp_ws", "delaunay", True, "SRP-WS"),
        Method("db_wos", "knn", False, "DB-WOS"),
        Method("db_ws", "knn", True, "DB-WS"),
        Method("scmr", "none", False, "SCMR"),
        Method(
            "mcmr", "knn", True, "MCMR", "scaled_previous", "one", True, True, True, 1000.0, True
        ),
    )
}
MESH_METHODS = ("srp_wos", "srp_ws", "db_wos", "db_ws")


def get_method(name: str) -> Method:
    try:
        return METHODS[name]
    except KeyError:
        raise ConfigError(f"method.name must be one of {sorted(METHODS)}, got {name!r}") from None
