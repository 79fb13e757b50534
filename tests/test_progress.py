"""The progress bar draws on a terminal and stays quiet otherwise."""

import io

from mcmr.experiments.progress import Progress


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_quiet_when_not_a_terminal():
    s = io.StringIO()
    with Progress(3, "sweep", stream=s) as p:
        for _ in range(3):
            p.step("job")
    assert s.getvalue() == ""


def test_draws_on_a_terminal():
    s = _Tty()
    with Progress(4, "sweep", stream=s, width=8) as p:
        p.step("a")
        p.step("b")
    out = s.getvalue()
    assert "sweep [--------] 0/4" in out
    assert "sweep [####----] 2/4" in out and out.endswith("\n")
    assert out.count("\r") == 3  # redrawn in place: start + two steps
