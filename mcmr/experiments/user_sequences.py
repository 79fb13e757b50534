"""A user's own capture as a sequence config (``mcmr sequence add``), outside the repository.

The config goes to ``<user config dir>/sequence/<name>.yaml``
(:func:`mcmr.core.paths.user_conf_dir`:
``$MCMR_CONF_DIR``, else ``~/.config/mcmr/conf``), which every composition puts on Hydra's search
path; ``hydra.searchpath=[file://DIR]`` works as well.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from omegaconf import OmegaConf

from mcmr.core.checks import is_positive
from mcmr.core.conventions import (
    DEFAULT_HANDEDNESS,
    DEFAULT_UP_AXIS,
    HANDEDNESS,
    UP_AXES,
    check_choice,
)
from mcmr.core.errors import ConfigError
from mcmr.experiments.compose import conf_dir, user_conf_dir
from mcmr.experiments.config import is_safe_name
from mcmr.io.atomic import atomic_write_text
from mcmr.io.readers import known_suffixes


def add_sequence(
    name: str,
    files: Sequence[str],
    out_dir: str | Path | None = None,
    unit: float = 1.0,
    fps: float | None = None,
    drop_first_frame: bool = False,
    contact: Sequence[str] | None = None,
    characters: Sequence[str] | None = None,
    force: bool = False,
    up_axis: str = DEFAULT_UP_AXIS,
    handedness: str = DEFAULT_HANDEDNESS,
) -> Path:
    """Write a sequence config for the motion ``files`` (one per character) and return its path.

    ``files`` are stored as given: relative paths are looked up in the data directory at run
    time, absolute ones used as they are. ``unit``: metres per file unit (CMU: 0.056444).
    """
    if not is_safe_name(name):
        raise ConfigError(
            f"sequence name {name!r}: use letters, digits, '_' and '-' (at most 64), "
            f"starting with a letter or digit"
        )
    if (conf_dir() / "sequence" / f"{name}.yaml").is_file():
        raise ConfigError(f"sequence {name!r} is one of mcmr's own: choose another name")
    if len(files) < 1:
        raise ConfigError("a sequence needs at least one motion file")
    suffixes = known_suffixes()  # every reader's (mcmr.io.readers)
    for f in files:
        if Path(f).suffix.lower() not in suffixes:
            raise ConfigError(f"{f}: not a motion file ({', '.join(suffixes)})")
        if not Path(f).is_absolute() and ".." in Path(f).parts:  # as mcmr run reads them
            raise ConfigError(
                f"{f}: '..' leaves the data directory; give a path in it or an absolute path"
            )
    names = list(characters) if characters else [chr(ord("A") + i) for i in range(len(files))]
    if len(names) != len(files) or len(set(names)) != len(names):
        raise ConfigError(f"--names must give {len(files)} distinct character names, got {names}")
    for n in names:
        if not is_safe_name(n):
            raise ConfigError(f"character name {n!r}: use letters, digits, '_' and '-'")
    check_choice(up_axis, UP_AXES, "--up-axis")
    check_choice(handedness, HANDEDNESS, "--handedness")
    if not is_positive(unit):
        raise ConfigError(f"--unit must be a finite number > 0, got {unit}")
    if fps is not None and not is_positive(fps):
        raise ConfigError(f"--fps must be a finite number > 0, got {fps}")
    if contact is not None and len(contact) != 2:
        raise ConfigError(f"--contact takes two joint names (one per character), got {contact}")
    root = Path(out_dir) if out_dir is not None else user_conf_dir()
    path = root / "sequence" / f"{name}.yaml"
    if path.exists() and not force:
        raise ConfigError(f"{path} exists (use --force to replace it)")
    cfg = {
        "name": name,
        "kind": "simple",
        "characters": [{"name": n, "file": str(f)} for n, f in zip(names, files, strict=True)],
        "unit": float(unit),
        "up_axis": up_axis,
        "handedness": handedness,
        "drop_first_frame": bool(drop_first_frame),
        "start": 0,
        "stop": None,
        "fps": fps,
        "contact": list(contact) if contact else None,
        "loop_to": None,
        "interaction_threshold": None,
        "contact_threshold": None,
    }
    header = f"# Written by `mcmr sequence add {name}`: a user's own capture (README).\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, header + OmegaConf.to_yaml(OmegaConf.create(cfg)))
    return path


def write_inferred_skeleton(
    name: str, sequence: Path, data_dir: str | None = None, force: bool = False
) -> Path:
    """Infer the skeleton of the sequence config ``sequence`` from its files (every joint
    choice and body-part map, :mod:`mcmr.body.topology`) and write it as a skeleton config
    ``<conf>/skeleton/<name>.yaml`` beside it, for the user to read and edit (then run with
    ``skeleton=<name>``). Runs without it infer the same skeleton themselves."""
    from mcmr.experiments.config import SequenceConfig, SkeletonConfig
    from mcmr.experiments.pipeline import (
        character_selection,
        complete_skeleton,
        load_options,
        load_scene,
        read_character,
    )

    out = sequence.parent.parent / "skeleton" / f"{name}.yaml"
    if (conf_dir() / "skeleton" / f"{name}.yaml").is_file():
        raise ConfigError(f"skeleton {name!r} is one of mcmr's own: choose another name")
    if out.exists() and not force:
        raise ConfigError(f"{out} exists (use --force to replace it)")
    seq = OmegaConf.to_object(
        OmegaConf.merge(OmegaConf.structured(SequenceConfig), OmegaConf.load(sequence))
    )
    auto = SkeletonConfig(name="auto", infer_joints=True)
    scene = load_scene(seq, auto, data_dir)
    skel = complete_skeleton(auto, scene)
    opts = load_options(seq)
    drop, ends = [], []
    for c in seq.characters:
        own, data = read_character(c, opts, data_dir)
        sel = character_selection(data, own, auto)
        drop += [j for j in sel.drop if j not in drop]
        ends += [j for j in sel.end_sites if j not in ends]
    cfg = {
        "defaults": ["auto", "_self_"],
        "name": name,
        "infer_joints": False,
        "drop": drop,
        "end_sites": ends,
        "merge_coincident": True,
        "stiffness": dict(skel.stiffness),
        "end_effectors": list(skel.end_effectors),
        "spine": list(skel.spine),
        "feet": list(skel.feet),
        "knees": list(skel.knees),
        "elbows": list(skel.elbows),
        "bone_class": dict(skel.bone_class),
        "foot_contact": {"joints": list(skel.foot_contact.joints)},
    }
    header = (
        f"# Inferred by `mcmr sequence add` from the files of sequence {seq.name!r} "
        f"(mcmr/body/topology.py): edit it, then run with skeleton={name}.\n"
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, header + OmegaConf.to_yaml(OmegaConf.create(cfg)))
    return out
