"""Fuzzing the BVH reader (hypothesis): any input gives a parsed motion or a BvhError."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_bvh import SYNTH

from mcmr.errors import BvhError, McmrError
from mcmr.io.bvh import parse_bvh
from mcmr.io.motion_file import LoadOptions, motion_from_bvh
from mcmr.joints import JointSelection

FUZZ = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
TOKENS = SYNTH.split()
VOCAB = sorted(set(TOKENS)) + ["-1e309", "nan", "inf", "1e308", "{", "}", "ROOT", "x", "", "-"]


def _check(text: str) -> None:
    try:
        data = parse_bvh(text, "fuzz.bvh")
    except BvhError as e:
        assert str(e).startswith("fuzz.bvh")
        return
    assert data.frames.shape[1] == sum(len(c) for c in data.channels)
    assert np.isfinite(data.frames).all() and np.isfinite(data.offsets).all()
    try:
        m = motion_from_bvh(data, LoadOptions(), JointSelection())
    except McmrError:
        return
    assert m.positions.shape[0] == data.n_frames


@FUZZ
@given(st.text(max_size=400))
def test_random_text(text):
    _check(text)


LINES = [ln.split() for ln in SYNTH.splitlines()]


@FUZZ
@given(
    st.lists(
        st.tuples(st.integers(0, len(LINES) - 1), st.integers(0, 12),
                  st.sampled_from(["del", "dup", "sub", "drop_line", "dup_line"]),
                  st.sampled_from(VOCAB)),
        min_size=1, max_size=5,
    )
)  # fmt: skip
def test_mutated_valid_file(edits):
    """Token and line edits of a valid file, line structure kept (most edits reach deep)."""
    lines = [list(t) for t in LINES]
    for li, ti, op, word in edits:
        li = min(li, len(lines) - 1)
        if li < 0:
            break
        toks = lines[li]
        ti = min(ti, max(len(toks) - 1, 0))
        if op == "drop_line":
            del lines[li]
        elif op == "dup_line":
            lines.insert(li, list(toks))
        elif not toks:
            toks.append(word)
        elif op == "del":
            del toks[ti]
        elif op == "dup":
            toks.insert(ti, toks[ti])
        else:
            toks[ti] = word
    _check("\n".join(" ".join(t) for t in lines))


def test_unmutated_file_parses():
    _check(SYNTH)
    assert parse_bvh(SYNTH).n_frames == 3


@FUZZ
@given(st.binary(max_size=300))
def test_random_bytes_decoded(raw):
    _check(raw.decode("latin-1"))
