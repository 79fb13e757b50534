"""The retargeting methods: the paper's four scenarios and the single-character baseline."""

from __future__ import annotations

from dataclasses import dataclass

from mcmr.errors import ConfigError


@dataclass(frozen=True)
class Method:
    """A method: which interaction mesh, and whether joint stiffness is used.

    ``mesh`` is 'delaunay', 'knn' or 'none' (the SCMR baseline, no interaction mesh).
    """

    name: str
    mesh: str
    stiffness: bool
    label: str

    @property
    def is_baseline(self) -> bool:
        return self.mesh == "none"


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("srp_wos", "delaunay", False, "SRP-WOS"),
        Method("srp_ws", "delaunay", True, "SRP-WS"),
        Method("db_wos", "knn", False, "DB-WOS"),
        Method("db_ws", "knn", True, "DB-WS"),
        Method("scmr", "none", False, "SCMR"),
    )
}
MESH_METHODS = ("srp_wos", "srp_ws", "db_wos", "db_ws")


def get_method(name: str) -> Method:
    try:
        return METHODS[name]
    except KeyError:
        raise ConfigError(f"method.name must be one of {sorted(METHODS)}, got {name!r}") from None
