"""Progress of long work wherever it runs: a progress bar (tqdm) on a terminal, log lines
otherwise (a logged ``mcmr reproduce > log 2>&1`` says what it is doing).

Without a terminal, :class:`Progress` logs (logger ``mcmr``, INFO) one line when the work
starts, then one each time another tenth of the jobs is done, or ``interval`` seconds after the
last line, and one at the end: which work, how far, the elapsed time and an estimate of the rest,
and the last job's note. :func:`log_to_stderr` shows those lines where nothing else configured
logging (the command line does it for ``mcmr reproduce`` and ``mcmr report``).
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Callable
from typing import TextIO

log = logging.getLogger("mcmr")


def _is_terminal(stream: TextIO) -> bool:
    return bool(getattr(stream, "isatty", lambda: False)())


def log_to_stderr(level: int = logging.INFO) -> None:
    """Log ``mcmr``'s INFO lines to stderr with a time stamp, unless a handler is already set."""
    if log.handlers or logging.getLogger().handlers:
        return
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("[%(asctime)s] %(message)s", "%Y-%m-%d %H:%M:%S"))
    log.addHandler(handler)
    log.setLevel(level)


class Progress:
    """``with Progress(total, "scale_sweep") as p: ... p.step("method=db_ws")``.

    Args:
        total: jobs to do. label: what they are (an experiment's name).
        stream: where a bar is drawn (stderr by default); a bar only if it is a terminal.
        interval: most seconds between two log lines (no terminal).
        clock: seconds (tests pass their own).
    """

    def __init__(
        self,
        total: int,
        label: str,
        stream: TextIO | None = None,
        interval: float = 60.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.total, self.label = max(int(total), 0), label
        self.stream = stream or sys.stderr
        self.interval, self.clock = interval, clock
        self.done, self._tenth, self._bar = 0, 0, None
        self.t0 = self._last = clock()

    def __enter__(self) -> Progress:
        if _is_terminal(self.stream):
            try:
                from tqdm import tqdm

                self._bar = tqdm(
                    total=self.total, desc=self.label, file=self.stream, unit="job",
                    dynamic_ncols=True, leave=True,
                )  # fmt: skip
                return self
            except Exception:  # a terminal that cannot be drawn on: log lines instead
                self._bar = None
        log.info("%s: %d jobs", self.label, self.total)
        return self

    def step(self, note: str = "") -> None:
        """One job done; ``note`` says which (shown beside the bar or in the line)."""
        self.done += 1
        if self._bar is not None:
            try:
                self._bar.set_postfix_str(note[:60], refresh=False)
                self._bar.update(1)
                return
            except Exception:  # progress never fails the work it reports on
                self._bar = None
        now = self.clock()
        tenth = (10 * self.done) // max(self.total, 1)
        if tenth > self._tenth or now - self._last >= self.interval or self.done == self.total:
            self._tenth, self._last = tenth, now
            log.info("%s", self.line(note, now))

    def line(self, note: str = "", now: float | None = None) -> str:
        """``label: done/total jobs (pct%), elapsed, ETA; last: note``."""
        now = self.clock() if now is None else now
        el = now - self.t0
        pct = 100 * self.done / max(self.total, 1)
        left = max(self.total - self.done, 0)
        eta = f"ETA {el / self.done * left:.0f} s" if self.done else "ETA unknown"
        last = f"; last: {note}" if note else ""
        return f"{self.label}: {self.done}/{self.total} jobs ({pct:.0f}%), {el:.0f} s, {eta}{last}"

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            try:
                self._bar.close()
            except Exception:
                pass
            self._bar = None
