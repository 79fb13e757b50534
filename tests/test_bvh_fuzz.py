"""Structure-aware fuzzing of the BVH reader: any file gives a parsed motion or a BvhError.

Random text never gets past ``HIERARCHY``, so the cases here are generated BVH files: random
trees (nesting up to and beyond :data:`mcmr.io.bvh.MAX_DEPTH`, several roots, End Site variants,
any channel count and order, names with spaces or latin-1 letters), random frame counts, frame
times and values, LF / CRLF / CR / mixed line endings, blank lines and tabs. 30% are left valid
(they must parse to exactly what was generated, and load with bones as long as their OFFSETs),
35% get one known defect (each must be a BvhError, most at a known line), 7% carry huge finite
values, 28% are valid files after random token and line edits (no oracle beyond the property).
Seeded: the same 500 cases on every run (about 2 s).

The property for every case: :func:`read_bvh` returns a :class:`BvhData` whose shapes agree
with each other, or raises :class:`BvhError` naming the file and, where it names a line, a
non-blank line of the file; :func:`motion_from_bvh` then returns a motion with finite positions
of the right shape or raises an :class:`McmrError`. Anything else fails the test.
"""

from __future__ import annotations

import math
import random
import string
from dataclasses import dataclass, field

import numpy as np
import pytest
from test_bvh import SYNTH

from mcmr.body.joints import JointSelection
from mcmr.core.errors import BvhError, McmrError
from mcmr.io.bvh import MAX_DEPTH, parse_bvh, read_bvh
from mcmr.io.motion_file import LoadOptions, motion_from_bvh

N_CASES = 500
SEED = 20240611
ROT = ("Xrotation", "Yrotation", "Zrotation")
POS = ("Xposition", "Yposition", "Zposition")
NONFINITE = ("nan", "NaN", "inf", "-inf", "Infinity", "1e400", "-1e309", "-1E999")


# --- Generated trees ----------------------------------------------------------------------


@dataclass
class Node:
    name: str  # file name (end sites: the name the parser gives them)
    end: bool
    offset: list[str]
    channels: list[str] = field(default_factory=list)
    children: list[Node] = field(default_factory=list)


def _num(rng: random.Random, lo: float, hi: float) -> str:
    v = rng.uniform(lo, hi)
    return rng.choice(
        [repr(v), f"{v:.6f}", f"{v:.3e}", str(int(v)), f"{v:.2f}", "0", "-0", "0.000000"]
    )


def _name(rng: random.Random, k: int) -> str:
    kind = rng.random()
    if kind < 0.1:
        return f"left arm {k}"  # a name with spaces: the parser joins the tokens
    if kind < 0.2:
        return f"Kopf\u00e4{k}"  # latin-1 letter: decoded as UTF-8 or, failing that, latin-1
    return rng.choice(["j", "Joint", "LeftUpLeg", "x_"]) + str(k)


def _channels(rng: random.Random, root: bool) -> list[str]:
    r = rng.random()
    if root or r < 0.15:
        return (
            rng.sample(POS, 3) + rng.sample(ROT, 3)
            if rng.random() < 0.8
            else rng.sample(POS + ROT, 6)
        )
    if r < 0.7:
        return rng.sample(ROT, 3)
    if r < 0.8:
        return []
    return rng.sample(POS + ROT, rng.randint(1, 5))


def _tree(rng: random.Random, budget: int, k0: int, chain: int = 0) -> list[Node]:
    """One or more roots (joints named j<k>); ``chain``: a single chain this deep instead."""
    counter = [k0]

    def joint(root: bool) -> Node:
        counter[0] += 1
        return Node(_name(rng, counter[0]), False, [_num(rng, -40, 40) for _ in range(3)],
                    _channels(rng, root))  # fmt: skip

    def end_sites(n: Node) -> None:
        for i in range(rng.choice([1, 1, 1, 2])):
            suffix = "_End" if i == 0 else f"_End{i + 1}"
            n.children.append(Node(n.name + suffix, True, [_num(rng, -20, 20) for _ in range(3)]))

    if chain:
        root = joint(True)
        cur = root
        for _ in range(chain - 1):
            nxt = joint(False)
            cur.children.append(nxt)
            cur = nxt
        if rng.random() < 0.5:
            end_sites(cur)
        return [root]

    roots = [joint(True) for _ in range(rng.choice([1, 1, 1, 1, 2]))]
    open_ = list(roots)
    n = len(roots)
    while n < budget:
        parent = rng.choice(open_)
        child = joint(False)
        parent.children.append(child)
        open_.append(child)
        n += 1
    for j in open_:
        if (not j.children and rng.random() < 0.8) or rng.random() < 0.1:
            end_sites(j)
    return roots


def _walk(roots: list[Node]):
    """(node, parent index, depth) in file order, depth 1 for a root."""
    out = []

    def rec(n: Node, parent: int, depth: int) -> None:
        out.append((n, parent, depth))
        me = len(out) - 1
        for c in n.children:
            rec(c, me, depth + 1)

    for r in roots:
        rec(r, -1, 1)
    return out


# --- A generated file: lines, and what the parser must make of it --------------------------


@dataclass
class Case:
    lines: list[str]  # one entry per line of the file (never containing a line break)
    kind: str
    expect: str = "any"  # 'ok' | 'error' | 'any'
    line: int | None = None  # 'error': the 0-based entry it must be reported at...
    min_line: int | None = None  # ...or at or after
    roots: list[Node] | None = None
    frames: list[list[str]] | None = None
    frame_time: str = ""
    sep: str = "\n"
    encoding: str = "utf-8"

    def text(self) -> str:
        if self.sep == "mixed":
            rng = random.Random(len(self.lines))
            out = []
            for i, ln in enumerate(self.lines):
                sep = rng.choice(["\n", "\r\n", "\r"])
                # "\r" then an empty line's "\n" would read as one CRLF: keep counts exact.
                if sep == "\r" and i + 1 < len(self.lines) and self.lines[i + 1] == "":
                    sep = "\n"
                out.append(ln + sep)
            return "".join(out)
        return self.sep.join(self.lines) + self.sep


def _emit(rng: random.Random, roots: list[Node], nframes_decl: int, frame_time: str,
          rows: list[list[str]]) -> tuple[list[str], dict]:  # fmt: skip
    """File lines for the tree and motion rows; ``where``: entry index of each node's keyword
    line, its '{', OFFSET, CHANNELS and '}' lines (by node id), and of the motion header."""
    lines: list[str] = []
    where: dict = {"node": {}, "open": {}, "offset": {}, "channels": {}, "close": {}}
    ind = "\t" if rng.random() < 0.3 else "  "

    def blank() -> None:
        if rng.random() < 0.05:
            lines.append(rng.choice(["", " ", "\t", "   "]))

    def rec(n: Node, depth: int, is_root: bool) -> None:
        pad = ind * depth if rng.random() < 0.9 else ""
        where["node"][id(n)] = len(lines)
        if n.end:
            lines.append(f"{pad}End Site")
        else:
            lines.append(f"{pad}{'ROOT' if is_root else 'JOINT'} {n.name}")
        blank()
        where["open"][id(n)] = len(lines)
        lines.append(f"{pad}{{")
        where["offset"][id(n)] = len(lines)
        lines.append(f"{pad}{ind}OFFSET {' '.join(n.offset)}")
        if not n.end and (n.channels or rng.random() < 0.5):
            where["channels"][id(n)] = len(lines)
            lines.append(f"{pad}{ind}CHANNELS {len(n.channels)} {' '.join(n.channels)}".rstrip())
        blank()
        for c in n.children:
            rec(c, depth + 1, False)
        where["close"][id(n)] = len(lines)
        lines.append(f"{pad}}}")

    lines.append("HIERARCHY")
    for r in roots:
        rec(r, 0, True)
    where["motion"] = len(lines)
    lines.append("MOTION")
    where["frames"] = len(lines)
    lines.append(f"Frames: {nframes_decl}")
    where["frame_time"] = len(lines)
    lines.append(f"Frame Time: {frame_time}")
    where["rows"] = []
    for row in rows:
        blank()
        where["rows"].append(len(lines))
        lines.append(" ".join(row))
    return lines, where


def _valid(rng: random.Random, k0: int = 0, chain: int = 0):
    roots = _tree(rng, rng.randint(1, 12), k0, chain)
    walk = _walk(roots)
    n_ch = sum(len(n.channels) for n, _, _ in walk)
    n = 0 if rng.random() < 0.05 else rng.randint(1, 6)
    rows = [[_num(rng, -180, 180) for _ in range(n_ch)] for _ in range(n)]
    ft = rng.choice(["0.0083333", "0.033333", "0.5", "1", "0.01", "4.1666e-3", "1e300"])
    return roots, rows, ft


def _sep(rng: random.Random) -> str:
    return rng.choices(["\n", "\r\n", "\r", "mixed"], [4, 3, 1, 2])[0]


def _next_content(lines: list[str], i: int) -> int:
    """The first non-blank entry at or after ``i``."""
    while i < len(lines) and lines[i].strip() == "":
        i += 1
    return i


def _defect(rng: random.Random, k: int) -> Case:
    """A valid file with one defect whose report the parser's rules fix."""
    deep = rng.random() < 0.06
    chain = rng.randint(MAX_DEPTH + 1, MAX_DEPTH + 4) if deep else 0
    roots, rows, ft = _valid(rng, chain=chain)
    walk = _walk(roots)
    joints = [n for n, _, _ in walk if not n.end]
    ends = [n for n, _, _ in walk if n.end]
    with_ch = [n for n in joints if n.channels]
    n_ch = sum(len(n.channels) for n in joints)
    lines, w = _emit(rng, roots, len(rows), ft, rows)
    case = Case(lines, "", "error", sep=_sep(rng), roots=roots)
    if deep:
        depth_of = {id(n): d for n, _, d in walk}
        first = next(n for n, _, _ in walk if depth_of[id(n)] > MAX_DEPTH)
        case.kind, case.line = "too_deep", w["node"][id(first)]
        return case
    kinds = ["bad_channel", "channel_count", "repeated_channel", "offset_nonfinite",
             "offset_count", "offset_text", "dup_name", "missing_open", "missing_close",
             "extra_close", "end_channels", "end_child", "end_no_offset", "end_spelling",
             "joint_no_name", "joint_no_offset", "root_keyword", "no_hierarchy", "truncate",
             "no_motion_keyword", "frames_more", "frames_fewer", "frames_bad", "frames_format",
             "frame_time_bad", "frame_time_format", "row_count", "row_nonfinite", "row_text",
             "no_frame_time", "no_motion"]  # fmt: skip
    motion_kinds = kinds[kinds.index("no_motion_keyword") :]
    kind = rng.choice(motion_kinds if rng.random() < 0.6 else kinds)
    case.kind = kind

    def at(i: int, text: str) -> None:
        lines[i] = text
        case.line = i

    if kind in ("bad_channel", "channel_count", "repeated_channel") and not with_ch:
        kind = case.kind = "offset_nonfinite"
    if kind in ("end_channels", "end_child", "end_no_offset", "end_spelling") and not ends:
        kind = case.kind = "joint_no_name"
    if kind in ("row_count", "row_nonfinite", "row_text") and not rows:
        kind = case.kind = "frames_fewer"
    if kind == "dup_name" and len(joints) < 2:
        kind = case.kind = "frames_more"
    if kind == "bad_channel":
        n = rng.choice(with_ch)
        ch = list(n.channels)
        ch[rng.randrange(len(ch))] = rng.choice(["Wrotation", "xrotation", "Xposition,", "X"])
        at(w["channels"][id(n)], f"CHANNELS {len(ch)} {' '.join(ch)}")
    elif kind == "channel_count":
        n = rng.choice(with_ch)
        cnt = rng.choice([str(len(n.channels) + rng.choice([-1, 1, 3])), "three", "3.0", ""])
        at(w["channels"][id(n)], f"CHANNELS {cnt} {' '.join(n.channels)}".replace("  ", " "))
    elif kind == "repeated_channel":
        n = rng.choice(with_ch)
        ch = [*n.channels, n.channels[0]]
        at(w["channels"][id(n)], f"CHANNELS {len(ch)} {' '.join(ch)}")
    elif kind == "offset_nonfinite":
        n = rng.choice(joints + ends)
        off = list(n.offset)
        off[rng.randrange(3)] = rng.choice(NONFINITE)
        at(w["offset"][id(n)], f"OFFSET {' '.join(off)}")
    elif kind == "offset_count":
        n = rng.choice(joints + ends)
        at(w["offset"][id(n)], f"OFFSET {' '.join(rng.choice([n.offset[:2], n.offset + ['1']]))}")
    elif kind == "offset_text":
        n = rng.choice(joints + ends)
        at(w["offset"][id(n)], rng.choice(["OFFSET 1,0,0 2 3", "OFFSET x 0 0", "OFFSET 0 0 1cm"]))
    elif kind == "dup_name":
        i, j = sorted(rng.sample(range(len(joints)), 2))
        kw = "ROOT" if lines[w["node"][id(joints[j])]].strip().startswith("ROOT") else "JOINT"
        at(w["node"][id(joints[j])], f"{kw} {joints[i].name}")
    elif kind == "missing_open":
        n = rng.choice(joints + ends)
        i = w["open"][id(n)]
        del lines[i]
        case.line = _next_content(lines, i)
        if case.line >= len(lines):  # pragma: no cover - a '{' is never last
            case.line = None
    elif kind == "missing_close":
        n = rng.choice(joints + ends)
        i = w["close"][id(n)]
        del lines[i]
        case.min_line = min(i, len(lines) - 1)
    elif kind == "extra_close":
        i = rng.randrange(1, w["motion"] + 1)
        lines.insert(i, "}")
        case.min_line = 0  # anywhere: a joint closed before its OFFSET is reported at its line
    elif kind == "end_channels":
        n = rng.choice(ends)
        i = w["offset"][id(n)] + 1
        lines.insert(i, "CHANNELS 1 Xrotation")
        case.line = i
    elif kind == "end_child":
        n = rng.choice(ends)
        i = w["offset"][id(n)] + 1
        lines[i:i] = ["JOINT inner", "{", "OFFSET 0 0 0", "}"]
        case.line = i
    elif kind == "end_no_offset":
        n = rng.choice(ends)
        del lines[w["offset"][id(n)]]
        case.line = w["node"][id(n)]  # reported at the End Site line when it closes
    elif kind == "end_spelling":
        n = rng.choice(ends)
        at(w["node"][id(n)], rng.choice(["end site", "End", "EndSite", "End site", "Site"]))
    elif kind == "joint_no_name":
        cand = [n for n in joints if lines[w["node"][id(n)]].strip().startswith("JOINT")]
        if cand:
            at(w["node"][id(rng.choice(cand))], "JOINT")
        else:
            at(w["node"][id(joints[0])], "ROOT")
    elif kind == "joint_no_offset":
        n = rng.choice(joints)
        del lines[w["offset"][id(n)]]
        case.line = w["node"][id(n)]
    elif kind == "root_keyword":
        at(w["node"][id(roots[0])], rng.choice([f"JOINT {roots[0].name}", "ROOT", "Root x"]))
    elif kind == "no_hierarchy":
        at(0, rng.choice(["HIERARCH", "hierarchy", "HIERARCHY x", "MOTION"]))
    elif kind == "truncate":
        cut = rng.randrange(1, w["motion"])
        del lines[cut:]
        case.line = max(i for i, ln in enumerate(lines) if ln.strip())  # the last line read
        if case.line in [w["close"][id(r)] for r in roots]:  # cut between two roots
            case.kind, case.line = "no_motion", None
    elif kind == "no_motion_keyword":
        at(w["motion"], rng.choice(["MOTIONS", "motion", "Motion:", "MOTION 1"]))
    elif kind == "frames_more":
        extra = [[_num(rng, -9, 9) for _ in range(n_ch)] for _ in range(rng.randint(1, 2))]
        rows_at = len(lines)
        lines += [" ".join(r) or "0" for r in extra]
        case.line = rows_at  # the first row beyond the declared count
    elif kind == "frames_fewer":
        declared = len(rows) + rng.randint(1, 3)
        lines[w["frames"]] = f"Frames: {declared}"
        case.line = max(i for i, ln in enumerate(lines) if ln.strip())
    elif kind == "frames_bad":
        at(w["frames"], f"Frames: {rng.choice(['-1', '3.0', 'three', '1e2', '0x3', '-0.5'])}")
    elif kind == "frames_format":
        at(w["frames"], rng.choice([f"Frames {len(rows)}", "Frames:", f"Frames: {len(rows)} 1",
                                    f"frames: {len(rows)}"]))  # fmt: skip
    elif kind == "frame_time_bad":
        bad = rng.choice(["0", "-0.01", "-0", "nan", "inf", "1e-400", "abc", "-inf"])
        at(w["frame_time"], f"Frame Time: {bad}")
    elif kind == "frame_time_format":
        at(w["frame_time"], rng.choice(["Frame Time 0.1", "FrameTime: 0.1", "Frame Time:",
                                        "Frame Time: 0.1 s", "Frame time: 0.1"]))  # fmt: skip
    elif kind == "row_count":
        i = rng.randrange(len(rows))
        row = list(rows[i])
        if row and rng.random() < 0.5:
            row.pop()
        else:
            row.append("0")
        at(w["rows"][i], " ".join(row) or "")
        if lines[case.line] == "":  # the only value removed: one row fewer
            case.line = max(j for j, ln in enumerate(lines) if ln.strip())
    elif kind == "row_nonfinite":
        i = rng.randrange(len(rows))
        row = list(rows[i])
        row[rng.randrange(len(row))] = rng.choice(NONFINITE)
        at(w["rows"][i], " ".join(row))
    elif kind == "row_text":
        i = rng.randrange(len(rows))
        row = list(rows[i])
        row[rng.randrange(len(row))] = rng.choice(["1,5", "x", "--1", "1e", "0x10"])
        at(w["rows"][i], " ".join(row))
    elif kind == "no_frame_time":
        del lines[w["frame_time"]]
        case.line = _next_content(lines, w["frame_time"])
        if case.line >= len(lines):  # no rows either: end of file after 'Frames:'
            case.line = w["frames"]
    elif kind == "no_motion":
        del lines[w["motion"] :]
        case.line = None  # 'missing MOTION section': no line to name
    return case


VOCAB = ["nan", "inf", "1e400", "-1e309", "1e308", "{", "}", "ROOT", "JOINT", "End", "Site",
         "OFFSET", "CHANNELS", "MOTION", "Frames:", "Frame", "Time:", "-0", "0", "3", "-1",
         "Xrotation", "Xposition", "1e-320", "\u00e9", "\x00", "#"]  # fmt: skip


def _mutant(rng: random.Random) -> Case:
    """A valid file after 1-4 random token and line edits (no oracle but the property)."""
    roots, rows, ft = _valid(rng)
    lines, w = _emit(rng, roots, len(rows), ft, rows)
    toks = [ln.split() for ln in lines]
    for _ in range(rng.randint(1, 4)):
        # Half the edits in the MOTION section: most hierarchy edits end the parse early.
        li = rng.randrange(w["motion"] if rng.random() < 0.5 else 0, len(toks))
        t = toks[li]
        op = rng.choice(["del_tok", "dup_tok", "sub_tok", "del_line", "dup_line", "swap_lines",
                         "move_line", "junk"])  # fmt: skip
        if op == "del_line" and len(toks) > 1:
            del toks[li]
        elif op == "dup_line":
            toks.insert(li, list(t))
        elif op in ("swap_lines", "move_line"):
            lj = rng.randrange(len(toks))
            if op == "swap_lines":
                toks[li], toks[lj] = toks[lj], toks[li]
            else:
                toks.insert(lj, toks.pop(li))
        elif op == "junk":
            junk = "".join(rng.choice(string.printable[:-5] + "\u00ff\u00e4") for _ in range(6))
            t.insert(rng.randint(0, len(t)), junk.replace(" ", ""))
        elif not t:
            t.append(rng.choice(VOCAB))
        else:
            ti = rng.randrange(len(t))
            if op == "del_tok":
                del t[ti]
            elif op == "dup_tok":
                t.insert(ti, t[ti])
            else:
                t[ti] = rng.choice(VOCAB)
    lines = [" ".join(t) for t in toks]
    return Case(lines, "mutant", sep=_sep(rng))


def generate(n: int = N_CASES, seed: int = SEED) -> list[Case]:
    rng = random.Random(seed)
    cases = []
    for k in range(n):
        r = rng.random()
        if r < 0.3:
            chain = rng.choice([MAX_DEPTH - 1, MAX_DEPTH]) if rng.random() < 0.05 else 0
            roots, rows, ft = _valid(rng, chain=chain)
            lines, _ = _emit(rng, roots, len(rows), ft, rows)
            c = Case(lines, "valid", "ok", roots=roots, frames=rows, frame_time=ft,
                     sep=_sep(rng), encoding=rng.choice(["utf-8", "utf-8", "latin-1"]))  # fmt: skip
            if chain:  # End Site below the deepest joint: one level too many for the chain
                c.kind = "valid_deep"
                if any(d > MAX_DEPTH for _, _, d in _walk(roots)):
                    c.expect = "error"
                    c.kind = "too_deep_end_site"
            cases.append(c)
        elif r < 0.65:
            cases.append(_defect(rng, k))
        elif r < 0.72:
            roots, rows, ft = _valid(rng)  # huge finite values in offsets and motion
            for n, _, _ in _walk(roots):
                n.offset = [rng.choice(["1e308", "-1.7e308", "1e200", o]) for o in n.offset]
            rows = [[rng.choice(["1e308", "-1e308", v]) for v in row] for row in rows]
            lines, _ = _emit(rng, roots, len(rows), ft, rows)
            cases.append(Case(lines, "huge", sep=_sep(rng)))
        else:
            cases.append(_mutant(rng))
    return cases


# --- The property ---------------------------------------------------------------------------


def _motion_line(lines: list[str]) -> int | None:
    """1-based number of the file's 'MOTION' line, if any."""
    return next((i + 1 for i, ln in enumerate(lines) if ln.strip() == "MOTION"), None)


def _check_bvh_error(e: BvhError, path: str, text: str, case: Case) -> None:
    lines = text.splitlines()
    assert e.path == path
    if e.line is None:
        assert str(e).startswith(f"{path}: ")
        # The parser knows a line for everything but a missing section or an empty file.
        assert "missing MOTION section" in str(e) or not text.strip(), str(e)
    else:
        assert str(e).startswith(f"{path}:{e.line}: "), str(e)
        assert 1 <= e.line <= len(lines), (e.line, len(lines))
        assert lines[e.line - 1].strip() != "", f"{e} points at a blank line"
    if case.line is not None and case.expect == "error":
        assert e.line == case.line + 1, f"{case.kind}: {e} (expected line {case.line + 1})"
    if case.min_line is not None:
        assert e.line is not None and e.line >= case.min_line + 1, f"{case.kind}: {e}"
    if case.kind == "no_motion":
        assert e.line is None and "missing MOTION" in str(e)


def _check_data(d, case: Case) -> None:
    J = len(d.names)
    assert len(d.parents) == len(d.offsets) == len(d.channels) == len(d.is_end_site) == J >= 1
    assert len(set(d.names)) == J
    assert all(-1 <= p < j for j, p in enumerate(d.parents))
    assert d.offsets.shape == (J, 3) and np.isfinite(d.offsets).all()
    widths = [len(c) for c in d.channels]
    assert d.frames.shape == (d.n_frames, sum(widths)) and np.isfinite(d.frames).all()
    assert list(d.channel_start) == list(np.cumsum([0] + widths[:-1]))
    assert not any(d.channels[j] for j in np.flatnonzero(d.is_end_site))
    assert math.isfinite(d.frame_time) and d.frame_time > 0
    if case.expect != "ok":
        return
    # A valid file: exactly what was generated.
    walk = _walk(case.roots)
    assert d.names == tuple(n.name for n, _, _ in walk)
    assert list(d.parents) == [p for _, p, _ in walk]
    assert list(d.is_end_site) == [n.end for n, _, _ in walk]
    assert d.channels == tuple(tuple(n.channels) for n, _, _ in walk)
    np.testing.assert_array_equal(d.offsets, [[float(v) for v in n.offset] for n, _, _ in walk])
    want = np.array([[float(v) for v in r] for r in case.frames]).reshape(d.frames.shape)
    np.testing.assert_array_equal(d.frames, want)
    assert d.frame_time == float(case.frame_time)


def _check_motion(d, case: Case) -> str:
    """Load the parsed data as the pipeline does; returns the outcome's name."""
    try:
        m = motion_from_bvh(d, LoadOptions(), JointSelection())
    except McmrError as e:
        assert d.path in str(e) or d.n_frames == 0, e
        return f"motion error {type(e).__name__}"
    assert m.positions.shape == (d.n_frames, len(m.skeleton.names), 3)
    assert m.fps == d.fps
    assert np.isfinite(m.positions).all(), "a parsed file gave non-finite positions"
    if case.expect == "ok":
        _check_forward_kinematics(d)
    return "motion"


def _check_forward_kinematics(d) -> None:
    """Every joint sits |OFFSET + its position channels| from its parent (rotations keep
    lengths); a root sits at its OFFSET plus its position channels."""
    m = motion_from_bvh(d, LoadOptions(), JointSelection(merge_coincident=False))
    keep = np.flatnonzero(~d.is_end_site)
    assert m.skeleton.names == tuple(d.names[j] for j in keep)
    pos = dict(zip(keep, np.moveaxis(m.positions, 1, 0), strict=True))
    for j in keep:
        t = np.broadcast_to(d.offsets[j], (d.n_frames, 3)).copy()
        for k, c in enumerate(d.channels[j]):
            if c in POS:
                t[:, POS.index(c)] += d.frames[:, d.channel_start[j] + k]
        p = d.parents[j]
        if p < 0:
            np.testing.assert_allclose(pos[j], t, rtol=1e-12, atol=1e-9)
        else:
            got = np.linalg.norm(pos[j] - pos[p], axis=-1)
            np.testing.assert_allclose(got, np.linalg.norm(t, axis=-1), rtol=1e-9, atol=1e-9)


def run_case(case: Case, path) -> str:
    """Write ``case`` to ``path``, read and load it; returns the outcome (asserting the
    property and the case's own oracle)."""
    text = case.text()
    path.write_bytes(text.encode(case.encoding, errors="replace"))
    text = path.read_bytes().decode(case.encoding)  # what the file holds (latin-1: same)
    try:
        d = read_bvh(path)
    except BvhError as e:
        assert case.expect != "ok", f"{case.kind}: a valid file was refused: {e}"
        _check_bvh_error(e, str(path), text, case)
        motion_at = _motion_line(text.splitlines())
        if e.line is not None and motion_at is not None and e.line >= motion_at:
            return "error in MOTION"
        return "error in HIERARCHY"
    assert case.expect != "error", f"{case.kind}: parsed a file with a defect"
    _check_data(d, case)
    return _check_motion(d, case)


def test_structure_aware_fuzz(tmp_path):
    cases = generate()
    outcomes: dict[str, int] = {}
    per_kind: dict[str, set] = {}
    f = tmp_path / "fuzz.bvh"
    with np.errstate(all="ignore"):
        for i, case in enumerate(cases):
            try:
                out = run_case(case, f)
            except AssertionError as e:
                raise AssertionError(f"case {i} ({case.kind}):\n{case.text()[:3000]}\n{e}") from e
            except Exception as e:  # anything but a BvhError or McmrError is a crash
                raise AssertionError(
                    f"case {i} ({case.kind}) crashed with {type(e).__name__}: {e}\n"
                    f"{case.text()[:3000]}"
                ) from e
            outcomes[out] = outcomes.get(out, 0) + 1
            per_kind.setdefault(case.kind, set()).add(out.split(" (")[0])
    n = len(cases)
    parsed = n - outcomes.get("error in MOTION", 0) - outcomes.get("error in HIERARCHY", 0)
    summary = f"{outcomes}"
    # The fuzzer must exercise the whole parser: many files parse, many fail in MOTION.
    assert parsed >= 0.2 * n, summary
    assert outcomes.get("error in MOTION", 0) >= 0.2 * n, summary
    assert outcomes.get("error in HIERARCHY", 0) >= 0.1 * n, summary
    assert outcomes.get("motion", 0) >= 0.15 * n, summary  # loaded to finite positions
    # Every defect kind occurred and was refused.
    assert len([k for k in per_kind if k not in ("valid", "mutant", "huge")]) >= 30, per_kind


def test_depth_limit_is_exact():
    """A chain exactly MAX_DEPTH deep parses; one level more is refused at that line."""

    def chain(depth: int) -> str:
        lines = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0", "CHANNELS 3 Xrotation Yrotation "
                 "Zrotation"]  # fmt: skip
        for k in range(1, depth):
            lines += [f"JOINT j{k}", "{", "OFFSET 0 1 0", "CHANNELS 1 Zrotation"]
        lines += ["}"] * depth + ["MOTION", "Frames: 1", "Frame Time: 0.1"]
        lines.append(" ".join(["10"] * (3 + depth - 1)))
        return "\n".join(lines)

    d = parse_bvh(chain(MAX_DEPTH), "deep.bvh")
    assert len(d.names) == MAX_DEPTH
    m = motion_from_bvh(d, LoadOptions(), JointSelection())
    assert np.isfinite(m.positions).all()
    with pytest.raises(BvhError, match=rf"^deep\.bvh:{2 + 4 * MAX_DEPTH}: joints nested deeper"):
        parse_bvh(chain(MAX_DEPTH + 1), "deep.bvh")


def test_unmutated_file_parses():
    d = parse_bvh(SYNTH, "synth.bvh")
    assert d.n_frames == 3 and d.names == ("root", "a", "a_End", "b")


HUGE_OFFSETS = """HIERARCHY
ROOT r
{
  OFFSET 1e308 0 0
  CHANNELS 3 Xposition Yposition Zposition
  JOINT a
  {
    OFFSET 1e308 0 0
  }
}
MOTION
Frames: 1
Frame Time: 0.1
0 0 0
"""


def test_huge_finite_values_are_a_bvh_error_not_infinite_positions():
    """Finite values near 1e308 used to parse and overflow to inf in forward kinematics."""
    with pytest.raises(BvhError, match=r"^huge\.bvh:\d+: OFFSET of 'r' has a value beyond"):
        parse_bvh(HUGE_OFFSETS, "huge.bvh")
    ok = HUGE_OFFSETS.replace("1e308", "1e8")
    m = motion_from_bvh(parse_bvh(ok, "ok.bvh"), LoadOptions(), JointSelection())
    assert np.isfinite(m.positions).all()
