"""Positions-only motion files: joint positions per frame with the joint tree, no rotations.

Two-person datasets and video pose estimators give joint positions, not BVH rotations.
mcmr's method works on positions, so a file of them goes through the same boundary as a BVH
(:mod:`mcmr.io.motion_file`: units, up axis, handedness, resampling, joint selection, skeleton
inference).

``.npz`` (``numpy.savez``, no pickled objects), keys:

- ``positions``: (n_frames, J, 3) joint positions in file units (declared as for a BVH:
  ``--unit``, ``--up-axis``);
- ``joint_names``: (J,) unique names (strings);
- ``parents``: (J,) parent index of each joint, -1 for a root, every parent before its
  children;
- ``fps``: the frame rate (a number > 0);
- optionally ``end_site``: (J,) bool, joints that are end sites (leaves carrying no rotation).

``.csv`` (long format, one row per frame and joint, a header row; what ``mcmr export`` writes
as ``positions.csv`` for a run of one character), columns:

- ``frame``: the frame number, 0 to n-1, every frame holding every joint once;
- ``joint``: the joint's name; ``parent``: its parent's name, empty for a root (the same on
  every frame);
- ``x``, ``y``, ``z``: its position in file units;
- optionally ``time_s``: seconds, giving the frame rate (frames evenly spaced; the rate is
  (n - 1) / the time span, taken as the whole number within 1e-5 of it, if any; else the
  sequence's ``source_fps`` must give it), ``end_site`` (0/1, true/false), and ``character``
  (one value: a file per character).

Rows may come in any order; joints are ordered parents first (in the order of first
appearance otherwise). Both go through one gate, :func:`parse_positions`.

The reader turns positions into the reader protocol's local transforms exactly: every local
rotation is the identity and every joint's local translation is its offset from its parent on
that frame, so forward kinematics gives the file's positions back (to rounding) and bone
lengths may vary from frame to frame, as they do in estimated poses. The rest offsets are the
first frame's. A file has no twist about its bones: an export of a run read from one chooses
the minimal rotation (:func:`mcmr.body.kinematics.min_rotation`) and says so.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mcmr.core.errors import FileFormatError
from mcmr.core.limits import MAX_ABS_VALUE, Limits, check_load
from mcmr.io.readers import register_reader


class PositionsError(FileFormatError):
    """A positions file cannot be read (the message names the file, key, frame and joint)."""

    def __init__(self, path: str, message: str) -> None:
        super().__init__(path, None, message)


MAX_NAME = 100
"""Longest joint name (characters)."""

KEYS = ("positions", "joint_names", "parents", "fps")
"""The keys a positions ``.npz`` must hold (``end_site`` is optional)."""


@dataclass(frozen=True)
class PositionsData:
    """A positions file's contents (the reader protocol's :class:`mcmr.io.readers.MotionData`).

    Attributes:
        path: where it was read from. names: (J,) joint names. parents: (J,) parent indices.
        positions: (n, J, 3) file units. offsets: (J, 3) the first frame's offsets from each
        joint's parent (the root's position for a root). is_end_site: (J,) bool.
        frame_rate: frames per second.
    """

    path: str
    names: tuple[str, ...]
    parents: np.ndarray
    positions: np.ndarray
    offsets: np.ndarray
    is_end_site: np.ndarray
    frame_rate: float
    has_rotations = False  # the exports choose a twist (minimal rotation)

    @property
    def fps(self) -> float:
        return self.frame_rate

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    def local_transforms(self, start: int, stop: int, unit: float) -> tuple[Rotation, np.ndarray]:
        p = self.positions[start:stop] * unit
        roots = self.parents < 0
        parent = np.where(roots, 0, self.parents)
        trans = p - np.where(roots[None, :, None], 0.0, p[:, parent])
        return Rotation.identity(trans.shape[0] * trans.shape[1]), trans


MAX_ARRAY_BYTES = 2**31
"""Largest array a positions file may hold once read (bytes), beside ``limits.memory_gb``:
checked from each member's header before it is decompressed."""


def _header(zf: zipfile.ZipFile, member: str) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype of an ``.npy`` member, from its header alone."""
    with zf.open(member) as fh:
        version = np.lib.format.read_magic(fh)
        read = {(1, 0): np.lib.format.read_array_header_1_0}.get(
            version, np.lib.format.read_array_header_2_0
        )
        shape, _, dtype = read(fh)
    return tuple(shape), np.dtype(dtype)


def _load(path: Path, limits: Limits) -> dict[str, np.ndarray]:
    """The arrays of a positions ``.npz``; every member's header is read and bounded first, so
    that a small file cannot expand into more memory than the limits allow."""
    size = path.stat().st_size
    if size > limits.max_file_bytes:
        mib = size / 2**20
        raise PositionsError(str(path), f"{mib:.1f} MiB, more than limits.max_file_mb")
    if not zipfile.is_zipfile(path):
        raise PositionsError(str(path), "not a numpy .npz archive (numpy.savez writes one)")
    wanted = (*KEYS, "end_site")
    try:
        with zipfile.ZipFile(path) as zf:  # one pass: every header bounded, then the arrays
            members = {m[:-4]: m for m in zf.namelist() if m.endswith(".npy")}
            missing = [k for k in KEYS if k not in members]
            if missing:
                raise PositionsError(
                    str(path),
                    f"no {missing[0]!r} array (a positions file holds {', '.join(KEYS)} and "
                    f"optionally end_site; it has {sorted(members)[:8]})",
                )
            for key in (k for k in wanted if k in members):
                shape, dtype = _header(zf, members[key])
                if dtype.hasobject:
                    raise PositionsError(
                        str(path), f"{key!r} holds Python objects: it cannot be read without "
                        f"pickle (write strings and numbers)"
                    )  # fmt: skip
                nbytes = int(np.prod(shape, dtype=np.float64)) * max(dtype.itemsize, 1)
                if nbytes > MAX_ARRAY_BYTES:
                    raise PositionsError(str(path), f"{key!r} is {shape}, too large to read")
                if key == "positions" and len(shape) == 3:
                    if (msg := check_load(limits, shape[0], shape[1])) is not None:
                        raise PositionsError(str(path), msg)
            arrays = {}
            for key in (k for k in wanted if k in members):
                with zf.open(members[key]) as fh:
                    arrays[key] = np.lib.format.read_array(fh, allow_pickle=False)
            return arrays
    except PositionsError:
        raise
    except Exception as e:  # a corrupt, encrypted or truncated member: the file, not a traceback
        raise PositionsError(str(path), f"cannot be read as a numpy .npz archive ({e})") from None


def parse_positions(arrays: dict[str, np.ndarray], path: str, limits: Limits) -> PositionsData:
    """Check and make canonical the arrays of a positions file (see the module docstring)."""
    pos = np.asarray(arrays["positions"])
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[0] < 1 or pos.shape[1] < 1:
        raise PositionsError(path, f"positions must be (n_frames, joints, 3), got {pos.shape}")
    if pos.dtype.kind not in "iuf":
        raise PositionsError(path, f"positions must be real numbers, got {pos.dtype}")
    n, J, _ = pos.shape
    if J > limits.max_joints:
        raise PositionsError(path, f"{J} joints, more than limits.max_joints = {limits.max_joints}")
    if n > limits.max_frames:
        raise PositionsError(path, f"{n} frames, more than limits.max_frames = {limits.max_frames}")
    pos = pos.astype(np.float64)
    bad = ~np.isfinite(pos).all(axis=2) | (np.abs(pos) > MAX_ABS_VALUE).any(axis=2)
    names_arr = np.asarray(arrays["joint_names"])
    if names_arr.shape != (J,) or names_arr.dtype.kind not in "US":
        raise PositionsError(
            path, f"joint_names must be {J} strings (one per joint), got {names_arr.dtype} "
            f"{names_arr.shape}"
        )  # fmt: skip
    try:
        names = tuple(v.decode() if isinstance(v, bytes) else str(v) for v in names_arr.tolist())
    except UnicodeDecodeError:
        raise PositionsError(path, "joint_names are bytes that are not UTF-8 text") from None
    for j, name in enumerate(names):
        if len(name) > MAX_NAME:
            raise PositionsError(path, f"joint_names[{j}] is longer than {MAX_NAME} characters")
    if bad.any():
        f, j = np.argwhere(bad)[0]
        raise PositionsError(
            path, f"positions at frame {f}, joint {names[j]!r} are not finite numbers within "
            f"{MAX_ABS_VALUE:g} ({int(bad.sum())} such entries)"
        )  # fmt: skip
    seen: dict[str, int] = {}
    for j, name in enumerate(names):
        if not name.strip():
            raise PositionsError(path, f"joint_names[{j}] is empty")
        if name in seen:
            raise PositionsError(path, f"joint name {name!r} repeated (joints {seen[name]}, {j})")
        seen[name] = j
    par = np.asarray(arrays["parents"])
    if par.shape != (J,) or par.dtype.kind not in "iu":
        raise PositionsError(path, f"parents must be {J} integers, got {par.dtype} {par.shape}")
    par = par.astype(np.int64)
    for j, p in enumerate(par):
        if not (-1 <= p < j):
            raise PositionsError(
                path, f"parents[{j}] (joint {names[j]!r}) is {p}: a parent must be -1 (a root) "
                f"or a joint listed before it"
            )  # fmt: skip
    fps = np.asarray(arrays["fps"])
    if fps.size != 1 or fps.dtype.kind not in "iuf" or not (0 < float(fps.ravel()[0]) < 1e6):
        raise PositionsError(path, f"fps must be one number > 0, got {fps.ravel()[:3]}")
    fps_v = float(fps.ravel()[0])
    if fps_v > limits.max_fps:
        raise PositionsError(path, f"fps {fps_v:g} exceeds limits.max_fps = {limits.max_fps:g}")
    end = np.zeros(J, dtype=bool)
    if "end_site" in arrays:
        e = np.asarray(arrays["end_site"])
        if e.shape != (J,) or e.dtype.kind != "b":
            raise PositionsError(path, f"end_site must be {J} booleans, got {e.dtype} {e.shape}")
        has_child = np.isin(np.arange(J), par)
        if (e & has_child).any():
            j = int(np.flatnonzero(e & has_child)[0])
            raise PositionsError(path, f"end_site: joint {names[j]!r} has children")
        end = e.copy()
    offsets = pos[0] - np.where((par < 0)[:, None], 0.0, pos[0, np.maximum(par, 0)])
    return PositionsData(path, names, par, pos, offsets, end, fps_v)


@register_reader(".npz")
def read_positions(
    path: Path, limits: Limits, quote: bool, source_fps: float | None
) -> PositionsData:
    """The positions reader (:mod:`mcmr.io.readers`). ``source_fps`` is applied by the caller."""
    p = Path(path)
    return parse_positions(_load(p, limits), str(p), limits)


CSV_COLUMNS = ("frame", "joint", "parent", "x", "y", "z")
"""The columns a positions ``.csv`` must have (``time_s``, ``end_site``, ``character``
optional)."""


def _csv_fail(path: str, line: int, message: str) -> PositionsError:
    return PositionsError(path, f"line {line}: {message}")


def _csv_table(path: Path, where: str):
    """The CSV as a table of stripped strings: UTF-8 (a BOM allowed), UTF-16 with a BOM, or
    else Latin-1, as the other text readers take."""
    import pandas as pd

    with open(path, "rb") as fh:
        head = fh.read(4)
    encodings = ["utf-16"] if head[:2] in (b"\xff\xfe", b"\xfe\xff") else ["utf-8-sig", "latin-1"]
    for enc in encodings:
        try:
            df = pd.read_csv(path, dtype=str, keep_default_na=False, skip_blank_lines=False,
                             index_col=False, encoding=enc)  # fmt: skip
            break
        except UnicodeError:
            continue
        except (pd.errors.ParserError, pd.errors.EmptyDataError, ValueError) as e:
            msg = str(e).strip().splitlines()[0][:120] if str(e).strip() else type(e).__name__
            raise PositionsError(where, f"not a CSV table ({msg})") from None
    else:
        raise PositionsError(where, "not text (UTF-8, UTF-16 or Latin-1)")
    return df.apply(lambda col: col.str.strip())


def _load_csv(
    path: Path, limits: Limits, source_fps: float | None, quote: bool = True
) -> dict[str, np.ndarray]:
    """The arrays of a positions ``.csv`` (see the module docstring), for
    :func:`parse_positions`. Errors name the file, the line and the column; they quote the
    file's text (at most 40 characters) only where ``quote``."""
    import pandas as pd

    where = str(path)
    size = path.stat().st_size
    if size > limits.max_file_bytes:
        mib = size / 2**20
        raise PositionsError(where, f"{mib:.1f} MiB, more than limits.max_file_mb")

    def show(v) -> str:
        if not quote:
            return "(not shown: the file is outside the data directory)"
        v = str(v)
        return repr(v[:40]) + ("..." if len(v) > 40 else "")

    df = _csv_table(path, where)
    cols = [str(c).strip().lower() for c in df.columns]
    twice = sorted({c for c in cols if cols.count(c) > 1})
    if twice:
        raise PositionsError(where, f"column {show(twice[0])} appears more than once")
    df.columns = cols
    missing = [c for c in CSV_COLUMNS if c not in df.columns]
    if missing:
        have = ", ".join(show(c) for c in cols[:10]) if quote else show("")
        raise PositionsError(
            where, f"no {missing[0]!r} column (a positions CSV has {', '.join(CSV_COLUMNS)}, "
            f"optionally time_s, end_site, character; it has {have})"
        )  # fmt: skip
    broken = df.apply(lambda col: col.str.contains("\n", regex=False)).any(axis=1).to_numpy()
    if broken.any():
        raise PositionsError(
            where, f"row {int(np.argmax(broken)) + 1} has a quoted field with a line break "
            f"(a positions CSV has one row per line)"
        )  # fmt: skip
    line = np.arange(len(df)) + 2  # the header is line 1
    blank = (df == "").all(axis=1).to_numpy()
    df, line = df[~blank].reset_index(drop=True), line[~blank]
    if len(df) == 0:
        raise PositionsError(where, "no rows after the header")
    if "character" in df.columns and df["character"].nunique() > 1:
        names = [show(v) for v in sorted(df["character"].unique())[:5]]
        raise PositionsError(
            where, f"holds several characters ({', '.join(names)}): give one file per character"
        )
    for c in ("frame", "joint"):
        empty = (df[c] == "").to_numpy()
        if empty.any():
            raise _csv_fail(where, int(line[np.argmax(empty)]), f"no {c}")
    num = {}
    for c in ("frame", "x", "y", "z", *(["time_s"] if "time_s" in df.columns else [])):
        v = pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=float)
        bad = ~np.isfinite(v) | (np.abs(v) > MAX_ABS_VALUE)
        if bad.any():
            k = int(np.argmax(bad))
            raise _csv_fail(where, int(line[k]), f"{c} {show(df[c][k])} is not a finite number "
                            f"within {MAX_ABS_VALUE:g} (frame {show(df['frame'][k])}, joint "
                            f"{show(df['joint'][k])})")  # fmt: skip
        num[c] = v
    frame = num["frame"]
    if (frame != np.round(frame)).any() or (frame < 0).any():
        k = int(np.argmax((frame != np.round(frame)) | (frame < 0)))
        raise _csv_fail(where, int(line[k]), f"frame {show(df['frame'][k])} is not a whole number "
                        f">= 0")  # fmt: skip
    frame = frame.astype(np.int64)
    names = list(dict.fromkeys(df["joint"]))  # first appearance order
    J, n = len(names), int(frame.max()) + 1
    if (msg := check_load(limits, n, J)) is not None:  # before the array is made
        raise PositionsError(where, msg)
    index = {nm: j for j, nm in enumerate(names)}
    jidx = df["joint"].map(index).to_numpy()
    # Parents: one per joint, the same on every row, naming a joint of the file.
    parent_of: dict[str, tuple[str, int]] = {}
    for k, (nm, par) in enumerate(zip(df["joint"], df["parent"], strict=True)):
        seen = parent_of.setdefault(nm, (par, int(line[k])))
        if seen[0] != par:
            raise _csv_fail(where, int(line[k]), f"joint {show(nm)} has parent {show(par)}, but "
                            f"{show(seen[0])} on line {seen[1]}")  # fmt: skip
    for nm, (par, ln) in parent_of.items():
        if par and par not in index:
            raise _csv_fail(where, ln, f"parent {show(par)} of joint {show(nm)} is not a joint "
                            f"of the file")  # fmt: skip
        if par == nm:
            raise _csv_fail(where, ln, f"joint {show(nm)} is its own parent")
    # Every (frame, joint) once.
    slot = frame * J + jidx
    order = np.argsort(slot, kind="stable")
    dup = np.flatnonzero(np.diff(slot[order]) == 0)
    if len(dup):
        a, b = order[dup[0]], order[dup[0] + 1]
        raise _csv_fail(where, int(line[b]), f"frame {frame[b]}, joint {show(df['joint'][b])} "
                        f"again (first on line {line[a]})")  # fmt: skip
    if len(slot) != n * J:
        have = np.zeros(n * J, dtype=bool)
        have[slot] = True
        f, j = divmod(int(np.argmin(have)), J)
        raise PositionsError(where, f"frame {f} has no row for joint {show(names[j])} (every "
                             f"frame 0 to {n - 1} needs every joint)")  # fmt: skip
    pos = np.zeros((n, J, 3))
    pos[frame, jidx] = np.stack([num["x"], num["y"], num["z"]], axis=1)
    # Parents first: a depth-first order from the roots, children in order of appearance.
    kids: dict[str, list[str]] = {}
    for nm in names:
        kids.setdefault(parent_of[nm][0], []).append(nm)
    ordered: list[str] = []
    stack = list(reversed(kids.get("", [])))
    while stack:
        nm = stack.pop()
        ordered.append(nm)
        stack.extend(reversed(kids.get(nm, [])))
    if len(ordered) != J:  # a cycle: joints never reached from a root
        lost = next(nm for nm in names if nm not in set(ordered))
        raise _csv_fail(where, parent_of[lost][1], f"joint {show(lost)} is on a cycle of "
                        f"parents (no root above it)")  # fmt: skip
    perm = np.array([index[nm] for nm in ordered])
    new = {nm: k for k, nm in enumerate(ordered)}
    arrays = {
        "positions": pos[:, perm],
        "joint_names": np.asarray(ordered),
        "parents": np.array([new[parent_of[nm][0]] if parent_of[nm][0] else -1 for nm in ordered]),
    }
    if "end_site" in df.columns:
        truth = {"1": True, "true": True, "0": False, "false": False, "": False}
        flags = df["end_site"].str.lower()
        bad = ~flags.isin(list(truth))
        if bad.any():
            k = int(np.argmax(bad.to_numpy()))
            raise _csv_fail(where, int(line[k]), f"end_site {show(df['end_site'][k])} is not "
                            f"0/1 or true/false")  # fmt: skip
        flag = flags.map(truth).to_numpy(dtype=bool)
        end = np.zeros(J, dtype=bool)
        end[jidx] = flag
        differs = flag != end[jidx]
        if differs.any():
            k = int(np.argmax(differs))
            raise _csv_fail(where, int(line[k]), f"end_site of joint {show(df['joint'][k])} "
                            f"differs from its other rows")  # fmt: skip
        arrays["end_site"] = end[perm]
    if source_fps is not None:
        fps = float(source_fps)
    elif "time_s" in num:
        t = np.zeros(n)
        t[frame] = num["time_s"]
        differs = np.abs(num["time_s"] - t[frame]) > 1e-9 * max(1.0, float(np.abs(t).max()))
        if differs.any():
            k = int(np.argmax(differs))
            raise _csv_fail(where, int(line[k]), f"time_s of frame {frame[k]} differs from its "
                            f"other rows")  # fmt: skip
        if n < 2:
            raise PositionsError(where, "one frame: time_s cannot give the frame rate (set the "
                                 "sequence's source_fps)")  # fmt: skip
        dt = np.diff(t)
        if not (dt > 0).all():
            raise PositionsError(where, "time_s does not increase from frame to frame (it gives "
                                 "the frame rate: or set the sequence's source_fps)")  # fmt: skip
        if np.ptp(dt) > 1e-3 * np.median(dt):
            raise PositionsError(where, f"time_s steps vary ({dt.min():.6g} to {dt.max():.6g} s): "
                                 f"frames must be evenly spaced")  # fmt: skip
        fps = (n - 1) / float(t[-1] - t[0])  # the whole span: rounded times cancel out
        if abs(fps - round(fps)) <= 1e-5 * fps:  # times written to a few decimals: 120, not
            fps = float(round(fps))  # 120.0000012
    else:
        raise PositionsError(where, "no time_s column and no source_fps: the frame rate is "
                             "unknown (add time_s, or set the sequence's source_fps)")  # fmt: skip
    arrays["fps"] = np.float64(fps)
    return arrays


@register_reader(".csv")
def read_positions_csv(
    path: Path, limits: Limits, quote: bool, source_fps: float | None
) -> PositionsData:
    """The positions CSV reader (:mod:`mcmr.io.readers`; the module docstring has the format)."""
    p = Path(path)
    return parse_positions(_load_csv(p, limits, source_fps, quote), str(p), limits)


def write_positions(
    path: str | Path,
    positions: np.ndarray,
    joint_names: tuple[str, ...] | list[str],
    parents: np.ndarray,
    fps: float,
    end_site: np.ndarray | None = None,
) -> Path:
    """Write a positions file (the format :func:`read_positions` reads), atomically."""
    from mcmr.io.atomic import atomic_write

    out = Path(path)
    arrays = {
        "positions": np.asarray(positions, dtype=np.float64),
        "joint_names": np.asarray([str(v) for v in joint_names]),
        "parents": np.asarray(parents, dtype=np.int64),
        "fps": np.float64(fps),
    }
    if end_site is not None:
        arrays["end_site"] = np.asarray(end_site, dtype=bool)

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)

    atomic_write(out, write)
    return out
