"""A minimal progress bar on stderr, drawn only when stderr is a terminal (quiet in CI/logs)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """``with Progress(total, "scale_sweep") as p: ... p.step("method=db_ws")``."""

    def __init__(self, total: int, label: str, stream: TextIO | None = None, width: int = 28):
        self.total, self.label, self.width = max(total, 1), label, width
        self.stream = stream or sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.done = 0
        self.t0 = time.perf_counter()

    def __enter__(self) -> Progress:
        self._draw("")
        return self

    def step(self, note: str = "") -> None:
        self.done += 1
        self._draw(note)

    def _draw(self, note: str) -> None:
        if not self.enabled:
            return
        fill = int(self.width * self.done / self.total)
        el = time.perf_counter() - self.t0
        eta = el / self.done * (self.total - self.done) if self.done else 0.0
        bar = "#" * fill + "-" * (self.width - fill)
        line = f"{self.label} [{bar}] {self.done}/{self.total} {el:5.0f}s eta {eta:4.0f}s {note}"
        self.stream.write("\r" + line[:118].ljust(118))
        self.stream.flush()

    def __exit__(self, *exc) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
