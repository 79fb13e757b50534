"""Progress of long work: a tqdm bar on a terminal, log lines per tenth of the jobs otherwise."""

from __future__ import annotations

import io
import logging

from mcmr.experiments.progress import Progress


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_without_a_terminal_a_line_per_tenth_and_after_the_interval(caplog):
    clock = _Clock()
    with caplog.at_level(logging.INFO, logger="mcmr"):
        with Progress(40, "scale_sweep", stream=io.StringIO(), interval=60.0, clock=clock) as p:
            for i in range(40):
                clock.t += 2.0 if i != 1 else 100.0  # job 2 takes 100 s: a line after it
                p.step(f"job={i}")
    lines = [r.getMessage() for r in caplog.records]
    assert lines[0] == "scale_sweep: 40 jobs"
    tenths = [m for m in lines if "jobs (" in m]
    # job 2 (after 100 s), then jobs 4, 8, ..., 40: one per tenth
    assert [m.split(":")[1].split()[0] for m in tenths] == ["2/40"] + [f"{4 * k}/40" for k in
                                                                          range(1, 11)]  # fmt: skip
    assert tenths[-1] == "scale_sweep: 40/40 jobs (100%), 178 s, ETA 0 s; last: job=39"
    assert tenths[1] == "scale_sweep: 4/40 jobs (10%), 106 s, ETA 954 s; last: job=3"


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_on_a_terminal_a_bar_and_no_log_lines(caplog):
    stream = _Terminal()
    with caplog.at_level(logging.INFO, logger="mcmr"):
        with Progress(5, "stress", stream=stream) as p:
            for i in range(5):
                p.step(f"variant=a{i}")
    assert not caplog.records
    text = stream.getvalue()
    assert "stress" in text and "5/5" in text and "variant=a4" in text


class _BrokenTerminal(io.StringIO):
    def isatty(self):
        return True

    def write(self, s):
        raise BrokenPipeError("the terminal went away")


def test_a_broken_terminal_never_fails_the_work(caplog):
    with caplog.at_level(logging.INFO, logger="mcmr"):
        with Progress(3, "stress", stream=_BrokenTerminal()) as p:
            for i in range(3):
                p.step(f"job={i}")
    assert any("stress: 3/3 jobs (100%)" in r.getMessage() for r in caplog.records)
