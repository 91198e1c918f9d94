"""Progress of a long job (sequences, footage, references) on stderr.

On a terminal it is one line redrawn in place: a bar, items done of the total,
items per second and the time left (from the mean rate so far, which is steady
for frame loops whose cost does not change). Anywhere else (a log file, CI, a
pipe) redrawing would fill the log with carriage returns, so it prints a plain
line at every tenth of the job or every ``log_interval_s`` seconds, whichever
comes first. stdout stays for the command's own result line.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _clock(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Progress:
    """``with Progress(total, "frames", label="sequence") as bar: ... bar.advance()``."""

    BAR_WIDTH = 24

    def __init__(self, total: int, unit: str = "frames", label: str = "", stream: TextIO | None = None,
                 enabled: bool = True, log_interval_s: float = 30.0, redraw_interval_s: float = 0.1,
                 clock=time.monotonic):
        self.total = max(0, int(total))
        self.unit = unit
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.log_interval_s = log_interval_s
        self.redraw_interval_s = redraw_interval_s
        self._clock = clock
        self.done = 0
        self._start = clock()
        self._last_draw = -float("inf")
        self._last_logged_tenth = 0
        self._drawn = False
        isatty = getattr(self.stream, "isatty", None)
        self.interactive = bool(isatty and isatty())

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def rate(self) -> float:
        """Items per second so far (0 before the first)."""
        elapsed = self._clock() - self._start
        return self.done / elapsed if elapsed > 0 and self.done else 0.0

    def line(self) -> str:
        rate = self.rate()
        left = (self.total - self.done) / rate if rate > 0 else None
        head = f"{self.label}: " if self.label else ""
        text = f"{head}{self.done}/{self.total} {self.unit}"
        if rate > 0:
            text += f", {rate:.2f} {self.unit}/s, {_clock(left)} left"
        return text

    def advance(self, n: int = 1) -> None:
        self.done = min(self.total, self.done + n) if self.total else self.done + n
        if not self.enabled:
            return
        now = self._clock()
        finished = self.done >= self.total
        if self.interactive:
            if finished or now - self._last_draw >= self.redraw_interval_s:
                filled = int(self.BAR_WIDTH * self.done / self.total) if self.total else self.BAR_WIDTH
                bar = "#" * filled + "." * (self.BAR_WIDTH - filled)
                self.stream.write(f"\r[{bar}] {self.line()}\x1b[K")
                self.stream.flush()
                self._last_draw = now
                self._drawn = True
            return
        tenth = int(10 * self.done / self.total) if self.total else 0
        if finished or tenth > self._last_logged_tenth or now - self._last_draw >= self.log_interval_s:
            self.stream.write(self.line() + "\n")
            self.stream.flush()
            self._last_logged_tenth = tenth
            self._last_draw = now

    def close(self) -> None:
        """Ends the redrawn line (an interrupted job leaves its last state on screen)."""
        if self.enabled and self.interactive and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False
